# PID on the UR5e (docs/arms.md, "The UR5e"). kp, ki, kd: found by arm-tune
# (design objective, batch engine, 10 s runs on both references, seed 0, UR's torque limits as --max-effort):
#   arm-tune --config-dir config/arms/ur5e --controller pid --objective design --trials 60 --workers 2 --duration 10 --max-torque-rms 150,150,150,28,28,28 --max-effort 150,150,150,28,28,28 --max-chattering 125000,125000,125000,23000,23000,23000 --out /tmp/ur5tune/pid
# best: trial 117 (60 complete of 124, 39 within the bounds), value 0.0014961 rad (the geometric mean
# of the 12 position RMSEs); initial_velocity zero as the paper's PID.
controller:
  ros__parameters:
    controller_type: pid
    initial_velocity: zero
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    kp: [1157.839456411227, 2525.617439369773, 6870.1188500126955, 684.153197957351, 903.8014716703058, 36.540771515143526]
    ki: [0.11724732690659084, 3789.86548128108, 2.836501023985166, 2843.991469671468, 0.7867674434470514, 320.9882921794431]
    kd: [9.730212159525493, 538.3617352169477, 9.876050586839051, 0.208502422943005, 5.858022781238425, 0.2653708731477654]
