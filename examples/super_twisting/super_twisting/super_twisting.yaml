# Controller 'super_twisting' (example plugin, examples/super_twisting).
# Used when the config directory has no super_twisting.yaml; the nominal model comes
# from the dataclass defaults (or the config directory's model.yaml where it is read).
controller:
  ros__parameters:
    controller_type: super_twisting  # Control law
    initial_velocity: reference  # Velocity assumed before a second sample exists (the arm starts on the reference)
    joint_names: [joint1, joint2]  # Joint names, in order
    lam: [20.0, 20.0]  # lambda: slope of the surface s = e' + lambda e [1/s]
    k1: [30.0, 30.0]  # k1: gain of -k1 |s|^(1/2) sign(s) [rad^(1/2) s^(-3/2)]
    k2: [500.0, 500.0]  # k2: gain of z' = -k2 sign(s) [rad/s^3]
