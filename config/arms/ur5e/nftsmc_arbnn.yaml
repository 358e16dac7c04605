# The proposed NFTSMC + TDE + ARBNN on the UR5e (the network has 2 n = 12 inputs) (docs/arms.md, "The UR5e"). delta, tde_error_bound, nn_error_bound: found by arm-tune
# (design objective, batch engine, 10 s runs on both references, seed 0, UR's torque limits as --max-effort):
#   arm-tune --config-dir config/arms/ur5e --controller nftsmc_arbnn --objective design --trials 60 --workers 2 --duration 10 --max-torque-rms 150,150,150,28,28,28 --max-chattering 125000,125000,125000,23000,23000,23000 --max-effort 150,150,150,28,28,28 --out /tmp/ur5tune/nftsmc_arbnn
# best: trial 26 (60 complete of 60, 45 within the bounds), value 1.03631e-05 rad (the geometric mean
# of the 12 position RMSEs); the other values are the paper's (c1, c2: joint 1's on joint 1, joint 2's on the others).
controller:
  ros__parameters:
    controller_type: nftsmc_arbnn
    initial_velocity: reference
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    c1: [1120.0, 320.0, 320.0, 320.0, 320.0, 320.0]
    c2: [25.0, 15.0, 15.0, 15.0, 15.0, 15.0]
    delta: [0.013804488042337713, 0.004259113308183383, 0.0012352227061177413, 1.0192687731729186, 0.03683494101019645, 0.4378751364921991]
    tde_error_bound: [0.07856797738953449, 0.31464571804448566, 0.04537184967475967, 1.4229492553196572, 8.213398287883209, 15.929894146324957]
    varpi: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    nn_error_bound: [0.042265237562360385, 0.027428680586759516, 0.006749890946182392, 0.011836072189724415, 1.2369018483616986e-06, 0.2583456166518599]
