# The example plugin (examples/computed_torque) on the three-link toy arm, when it is installed.
controller:
  ros__parameters:
    controller_type: computed_torque
    initial_velocity: zero
    joint_names: [joint1, joint2, joint3]
    kp: [2500.0, 2500.0, 2500.0]  # Kp per joint [1/s^2]
    kd: [100.0, 100.0, 100.0]  # Kd per joint [1/s]
