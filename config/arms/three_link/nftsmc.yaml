# NFTSMC on the three-link toy arm: the paper's gains on joints 1 and 2, joint 2's on joint 3 but eta:
# the light end link feels the other joints' model error through M0^-1, so |Delta + N| is larger
# there (eta 30 lets its error grow to 0.08 rad in 0.5 s, 100 keeps it under 1e-3 rad).
controller:
  ros__parameters:
    controller_type: nftsmc
    initial_velocity: reference
    joint_names: [joint1, joint2, joint3]
    c1: [1120.0, 320.0, 320.0]  # c1 = diag(...)
    c2: [25.0, 15.0, 15.0]  # c2 = diag(...)
    delta: [0.1, 0.1, 0.1]  # delta: reaching margin [rad/s^2]
    lumped_bound: [13.0, 30.0, 100.0]  # eta: bound on |Delta + N| [rad/s^2]
