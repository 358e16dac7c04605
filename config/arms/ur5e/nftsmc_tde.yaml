# NFTSMC + TDE on the UR5e (docs/arms.md, "The UR5e"). delta, tde_error_bound: found by arm-tune
# (design objective, batch engine, 10 s runs on both references, seed 0, UR's torque limits as --max-effort):
#   arm-tune --config-dir config/arms/ur5e --controller nftsmc_tde --objective design --trials 60 --workers 2 --duration 10 --max-torque-rms 150,150,150,28,28,28 --max-chattering 125000,125000,125000,23000,23000,23000 --max-effort 150,150,150,28,28,28 --out /tmp/ur5tune/nftsmc_tde
# best: trial 59 (60 complete of 60, 45 within the bounds), value 1.07414e-05 rad (the geometric mean
# of the 12 position RMSEs); the other values are the paper's (c1, c2: joint 1's on joint 1, joint 2's on the others).
controller:
  ros__parameters:
    controller_type: nftsmc_tde
    initial_velocity: reference
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    c1: [1120.0, 320.0, 320.0, 320.0, 320.0, 320.0]
    c2: [25.0, 15.0, 15.0, 15.0, 15.0, 15.0]
    delta: [0.0018901464951650059, 0.2756482829011965, 0.0036451909272786007, 0.02866578145963862, 0.20503534938061088, 3.8019996258862703]
    tde_error_bound: [0.011558085844254867, 0.07026114237877862, 0.015075534365601946, 2.755358451448619, 2.0893547735261815, 19.508115014256365]
