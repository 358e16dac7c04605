# PID on the three-link toy arm: the paper's gains on joints 1 and 2; joint 3 (the light link)
# with lower gains so that D dt / M33 stays well below the backward difference's limit.
controller:
  ros__parameters:
    controller_type: pid
    initial_velocity: zero
    joint_names: [joint1, joint2, joint3]
    kp: [100.0, 100.0, 30.0]  # P gain per joint
    ki: [50.0, 50.0, 15.0]  # I gain per joint
    kd: [100.0, 100.0, 30.0]  # D gain per joint
