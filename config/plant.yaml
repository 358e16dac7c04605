# Simulated arm (arm_sim.plant.PlantConfig): Section 4.1 of the paper; the nominal model (Table 1)
# is model.yaml's, scaled by model_error.
# Loaded by the plant node (--ros-args --params-file) and by arm-experiment.
# The node's own parameters are not here (arm_controller/nodes/plant/config.py): PlantNodeConfig for
# both modes, LockstepConfig for mode lockstep (the default), RealtimeConfig for mode realtime; a
# parameter of the other mode is refused.
plant:
  ros__parameters:
    dt: 0.0001  # Integration step [s]; a whole number of ns
    duration: 10.0  # Length of a run [s] (the graph plant stops after it)
    seed: 0  # Seed of the disturbance generator
    model_error: 0.2  # Relative model error e: M = (1 + e) M0, same for C and G
    viscous_friction: 0.3  # Viscous friction B [N m s/rad]
    coulomb_friction: 0.285  # Coulomb friction Qc [N m]
    disturbance_bound: [0.01, 0.01]  # Bound of the uniform white-noise disturbance d per joint [N m]
    payload_amplitude: [0.5, 0.3]  # Payload torque amplitude per joint [N m]
    payload_frequency: 1.0  # Payload angular frequency [rad/s]
    payload_scale: 1.0  # Multiplier on the payload torque
    payload_mode: sinusoidal  # Payload: sinusoidal (paper) or switched (payload_torque from grasp to release)
    payload_torque: [1.0, 0.5]  # Switched payload torque per joint [N m]
    payload_grasp: 1.0  # Switched payload: grasp time [s]
    payload_release: 5.5  # Switched payload: release time [s]
    backlash_width: 0.1  # Backlash band width b [N m] (Eq. 12)
    enable_model_error: true  # Apply the model error
    enable_friction: true  # Apply friction
    enable_disturbance: true  # Apply the white-noise disturbance
    enable_payload: true  # Apply the payload torque
    enable_backlash: true  # Apply backlash to the command
    # initial_position, initial_velocity (default [0.0, 0.0]): arm-experiment starts the arm on the reference;
    # a plant node started alone takes -p initial_position:=[q1, q2]
