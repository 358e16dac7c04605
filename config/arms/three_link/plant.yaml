# The simulated three-link toy arm (arm_sim.plant.PlantConfig): the paper's Section 4.1 plant
# (model error, friction, noise, payload, backlash) on urdf/three_link.urdf; one value per joint.
plant:
  ros__parameters:
    dt: 0.0001  # Integration step [s]; a whole number of ns
    duration: 10.0  # Length of a run [s]
    seed: 0  # Seed of the disturbance generator
    model_error: 0.2  # Relative model error e: M = (1 + e) M0, same for C and G
    viscous_friction: 0.3  # Viscous friction B [N m s/rad]
    coulomb_friction: 0.285  # Coulomb friction Qc [N m]
    disturbance_bound: [0.01, 0.01, 0.01]  # Bound of the uniform white-noise disturbance d per joint [N m]
    payload_amplitude: [0.5, 0.3, 0.1]  # Payload torque amplitude per joint [N m]
    payload_frequency: 1.0  # Payload angular frequency [rad/s]
    payload_scale: 1.0  # Multiplier on the payload torque
    payload_mode: sinusoidal  # Payload: sinusoidal (paper) or switched
    payload_torque: [1.0, 0.5, 0.2]  # Switched payload torque per joint [N m]
    payload_grasp: 1.0  # Switched payload: grasp time [s]
    payload_release: 5.5  # Switched payload: release time [s]
    backlash_width: 0.1  # Backlash band width b [N m] (Eq. 12)
