# Controller 'nftsmc_arbnn' (arm_controller.config.ProposedConfig).
# Nominal model M0, C0, G0 (Table 1) first, then the law's gains (Section 4.1).
# Loaded by `ros2 run arm_controller nftsmc_arbnn` and by arm-experiment.
controller:
  ros__parameters:
    m1: 2.0  # Mass of link 1 [kg]
    m2: 0.85  # Mass of link 2 [kg]
    l1: 0.35  # Length of link 1 [m]
    l2: 0.31  # Length of link 2 [m]
    lc1: 0.175  # Centre of mass of link 1 [m]
    lc2: 0.155  # Centre of mass of link 2 [m]
    i1: 0.06125  # Inertia of link 1 about its CoM [kg m^2]
    i2: 0.02042  # Inertia of link 2 about its CoM [kg m^2]
    g: 9.81  # Gravity [m/s^2]
    controller_type: nftsmc_arbnn  # Control law
    # trajectory (default periodic): set by arm-experiment --trajectories; a node takes -p trajectory:=...
    initial_velocity: zero  # Velocity assumed before a second sample exists (paper silent)
    joint_names: [joint1, joint2]  # Joint names, in order
    p: 9  # Surface exponent numerator p (odd, 1 < p/l < 2)
    l: 7  # Surface exponent denominator l (odd)
    alpha: 1.5  # Surface exponent alpha (> p/l)
    c1: [1120.0, 320.0]  # c1 = diag(...)
    c2: [25.0, 15.0]  # c2 = diag(...)
    delta: [0.1, 0.1]  # delta: reaching margin [rad/s^2] (Eqs. 32, 45)
    switching: sign  # Switching function: sign (paper) or saturation sat(s/boundary_layer)
    boundary_layer: 0.001  # Boundary layer of the saturation switching [s units]
    tde_delay: 1  # TDE delay L in samples (Eq. 40)
    tde_alignment: central  # Which measured acceleration stands for a(t-L)
    tde_error_bound: [4.1, 23.1]  # rho: bound on the TDE error |eps| [rad/s^2] (Eq. 44)
    varpi: [1.0, 1.0]  # varpi = diag(...) (Eq. 45)
    nn_error_bound: [0.0001, 0.001]  # varphi: bound on the NN error |Delta N| [rad/s^2] (Eq. 44)
    nn_inputs: state  # NN input: state [q, q'] or error [e, e'] (paper silent)
    nn_centres: [-1.0, -0.5, 0.0, 0.5, 1.0]  # Centre levels; node j sits at level_j * (1,1,1,1) (paper silent)
    nn_width: 1.0  # Gaussian width b (paper silent)
    nn_learning_rate: 1.0  # Lambda = lambda I (paper: I)
    nn_leakage: 1.0  # phi = phi I (paper: I)
    enable_nn: true  # Use the ARBNN term (ablation switch)
