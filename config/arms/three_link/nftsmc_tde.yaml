# NFTSMC + TDE on the three-link toy arm: the paper's gains on joints 1 and 2, joint 2's on joint 3.
controller:
  ros__parameters:
    controller_type: nftsmc_tde
    initial_velocity: reference
    joint_names: [joint1, joint2, joint3]
    c1: [1120.0, 320.0, 320.0]  # c1 = diag(...)
    c2: [25.0, 15.0, 15.0]  # c2 = diag(...)
    delta: [0.1, 0.1, 0.1]  # delta: reaching margin [rad/s^2]
    tde_error_bound: [4.1, 23.1, 23.1]  # rho: bound on the TDE error |eps| [rad/s^2]
