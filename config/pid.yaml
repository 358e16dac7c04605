# Controller 'pid' (arm_controller.config.PIDConfig).
# Nominal model M0, C0, G0 (Table 1) first, then the law's gains (Section 4.1).
# Loaded by `ros2 run arm_controller pid` and by arm-experiment.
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
    controller_type: pid  # Control law
    # trajectory (default periodic): set by arm-experiment --trajectories; a node takes -p trajectory:=...
    initial_velocity: zero  # Velocity assumed before a second sample exists (paper silent)
    joint_names: [joint1, joint2]  # Joint names, in order
    kp: [100.0, 100.0]  # P gain per joint
    ki: [50.0, 50.0]  # I gain per joint
    kd: [100.0, 100.0]  # D gain per joint
