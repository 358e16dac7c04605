# NFTSMC on the UR5e (docs/arms.md, "The UR5e"). delta, lumped_bound: found by arm-tune
# (design objective, batch engine, 10 s runs on both references, seed 0; no --max-effort, the chattering bound at
# 2 u_max / dt and one search range per joint: NFTSMC tracks only beyond UR's shoulder limit, docs/arms.md):
#   arm-tune --config-dir config/arms/ur5e --controller nftsmc --objective design --trials 20 --workers 2 --duration 10 --max-torque-rms 150,150,150,28,28,28 --max-chattering 3000000,3000000,3000000,560000,560000,560000 --range eta=1:50 --range eta_3=20:200 --range eta_4=200:5000 --range eta_5=200:5000 --range eta_6=3000:20000 --out /tmp/ur5tune/nftsmc8
# best: trial 16 (20 complete of 20, 8 within the bounds), value 0.000582154 rad (the geometric mean
# of the 12 position RMSEs); the other values are the paper's (c1, c2: joint 1's on joint 1, joint 2's on the others).
controller:
  ros__parameters:
    controller_type: nftsmc
    initial_velocity: reference
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    c1: [1120.0, 320.0, 320.0, 320.0, 320.0, 320.0]
    c2: [25.0, 15.0, 15.0, 15.0, 15.0, 15.0]
    delta: [0.04099942205014797, 0.21307035729296753, 0.24018247261621098, 5.976508259418129, 0.6935885468717055, 0.03163601359076256]
    lumped_bound: [10.985672447724891, 10.5185347068508, 27.438708790766622, 249.87180417165786, 732.003535855169, 14705.268504723683]
