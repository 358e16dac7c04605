# Controller 'nftsmc_arbnn' (arm_controller.controllers.config.ProposedConfig).
# The law's gains (Section 4.1); the nominal model M0, C0, G0 (Table 1) is model.yaml's.
# Loaded by `ros2 run arm_controller nftsmc_arbnn` and by arm-experiment.
controller:
  ros__parameters:
    controller_type: nftsmc_arbnn  # Control law
    # trajectory (default periodic): set by arm-experiment --trajectories; a node takes -p trajectory:=...
    initial_velocity: reference  # Velocity assumed before a second sample exists (paper silent; README, Modelling choices)
    joint_names: [joint1, joint2]  # Joint names, in order
    p: 9  # Surface exponent numerator p (odd, 1 < p/l < 2)
    l: 7  # Surface exponent denominator l (odd)
    alpha: 1.5  # Surface exponent alpha (> p/l)
    c1: [1120.0, 320.0]  # c1 = diag(...)
    c2: [25.0, 15.0]  # c2 = diag(...)
    delta: [0.016194734596855505, 3.3874371239237284]  # delta: reaching margin [rad/s^2] (Eqs. 32, 45)
    switching: sign  # Switching function: sign (paper) or saturation sat(s/boundary_layer)
    boundary_layer: 0.001  # Boundary layer of the saturation switching [s units]
    tde_delay: 1  # TDE delay L in samples (Eq. 40)
    tde_alignment: central  # Which measured acceleration stands for a(t-L)
    tde_error_bound: [8.345665409608264, 41.81472506524923]  # rho: bound on the TDE error |eps| [rad/s^2] (Eq. 44)
    varpi: [1.0, 1.0]  # varpi = diag(...) (Eq. 45)
    nn_error_bound: [5.585623733827473e-06, 0.0655742793646337]  # varphi: bound on the NN error |Delta N| [rad/s^2] (Eq. 44)
    nn_inputs: state  # NN input: state [q, q'] or error [e, e'] (paper silent)
    nn_centres: [-1.0, -0.5, 0.0, 0.5, 1.0]  # Centre levels; node j sits at level_j * (1,1,1,1) (paper silent)
    nn_width: 1.0  # Gaussian width b (paper silent)
    nn_learning_rate: 1.0  # Lambda = lambda I (paper: I)
    nn_leakage: 1.0  # phi = phi I (paper: I)
    enable_nn: true  # Use the ARBNN term (ablation switch)
