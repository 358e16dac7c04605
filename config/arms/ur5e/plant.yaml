# The simulated UR5e (arm_sim.plant.PlantConfig): the paper's Section 4.1 plant (model error,
# friction, noise, payload, backlash) on urdf/ur5e.urdf; one value per joint where the config
# has one (docs/arms.md, "The UR5e" says how each value was scaled from the paper's arm).
plant:
  ros__parameters:
    dt: 0.0001  # Integration step [s]; a whole number of ns
    duration: 10.0  # Length of a run [s]
    seed: 0  # Seed of the disturbance generator
    model_error: 0.2  # Relative model error e: M = (1 + e) M0, same for C and G (the paper's 20 %)
    viscous_friction: 0.3  # Viscous friction B [N m s/rad] (one value for all joints: the paper's)
    coulomb_friction: 0.285  # Coulomb friction Qc [N m] (one value for all joints: the paper's)
    disturbance_bound: [0.05, 0.05, 0.05, 0.01, 0.01, 0.01]  # White-noise bound per joint [N m]: the paper's 0.01 on the wrists, x5 on the 150 N m joints
    payload_amplitude: [1.0, 4.0, 2.0, 0.5, 0.5, 0.1]  # Payload torque amplitude per joint [N m]: a 0.5 kg tool mass at the flange
    payload_frequency: 1.0  # Payload angular frequency [rad/s]
    payload_scale: 1.0  # Multiplier on the payload torque
    payload_mode: sinusoidal  # Payload: sinusoidal (paper) or switched
    payload_torque: [2.0, 8.0, 4.0, 1.0, 1.0, 0.2]  # Switched payload torque per joint [N m]: twice the amplitude (the paper's ratio)
    payload_grasp: 1.0  # Switched payload: grasp time [s]
    payload_release: 5.5  # Switched payload: release time [s]
    backlash_width: 0.1  # Backlash band width b [N m] (Eq. 12; one value for all joints: the paper's)
