controller:
  ros__parameters:
    controller_type: nftsmc
    initial_velocity: reference
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    c1: [1120.0, 320.0, 320.0, 320.0, 320.0, 320.0]
    c2: [25.0, 15.0, 15.0, 15.0, 15.0, 15.0]
    delta: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
    lumped_bound: [13.0, 30.0, 30.0, 100.0, 100.0, 100.0]
