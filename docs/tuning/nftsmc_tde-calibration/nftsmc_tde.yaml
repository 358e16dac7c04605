# Controller 'nftsmc_tde' (arm_controller.controllers.config.NFTSMCTDEConfig).
# The law's gains (Section 4.1); the nominal model M0, C0, G0 (Table 1) is model.yaml's.
# Loaded by `ros2 run arm_controller nftsmc_tde` and by arm-experiment.
controller:
  ros__parameters:
    controller_type: nftsmc_tde  # Control law
    # trajectory (default periodic): set by arm-experiment --trajectories; a node takes -p trajectory:=...
    initial_velocity: reference  # Velocity assumed before a second sample exists (paper silent; README, Modelling choices)
    joint_names: [joint1, joint2]  # Joint names, in order
    p: 9  # Surface exponent numerator p (odd, 1 < p/l < 2)
    l: 7  # Surface exponent denominator l (odd)
    alpha: 1.5  # Surface exponent alpha (> p/l)
    c1: [1120.0, 320.0]  # c1 = diag(...)
    c2: [25.0, 15.0]  # c2 = diag(...)
    delta: [4.0170428643305955, 7.902275709272131]  # delta: reaching margin [rad/s^2] (Eqs. 32, 45)
    switching: sign  # Switching function: sign (paper) or saturation sat(s/boundary_layer)
    boundary_layer: 0.001  # Boundary layer of the saturation switching [s units]
    tde_delay: 1  # TDE delay L in samples (Eq. 40)
    tde_alignment: central  # Which measured acceleration stands for a(t-L)
    tde_error_bound: [28.215930824214666, 49.80320229730611]  # rho: bound on the TDE error |eps| [rad/s^2] (Eq. 44)
