controller:
  ros__parameters:
    controller_type: pid
    initial_velocity: zero
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    kp: [100.0, 100.0, 100.0, 30.0, 30.0, 30.0]
    ki: [50.0, 50.0, 50.0, 15.0, 15.0, 15.0]
    kd: [100.0, 100.0, 100.0, 30.0, 30.0, 30.0]
