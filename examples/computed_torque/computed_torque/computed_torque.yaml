# Controller 'computed_torque' (example plugin, examples/computed_torque).
# Used when the config directory has no computed_torque.yaml; the nominal model comes
# from the dataclass defaults (or the config directory's model.yaml where it is read).
controller:
  ros__parameters:
    controller_type: computed_torque  # Control law
    initial_velocity: zero  # Velocity assumed before a second sample exists
    joint_names: [joint1, joint2]  # Joint names, in order
    kp: [2500.0, 2500.0]  # Kp per joint [1/s^2]: natural frequency 50 rad/s
    kd: [100.0, 100.0]  # Kd per joint [1/s]: critically damped
