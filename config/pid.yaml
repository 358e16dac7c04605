# Controller 'pid' (arm_controller.controllers.config.PIDConfig).
# The law's gains (Section 4.1); PID uses no model terms (model.yaml is for the laws that do).
# Loaded by `ros2 run arm_controller pid` and by arm-experiment.
controller:
  ros__parameters:
    controller_type: pid  # Control law
    # trajectory (default periodic): set by arm-experiment --trajectories; a node takes -p trajectory:=...
    initial_velocity: zero  # Velocity assumed before a second sample exists (paper silent)
    joint_names: [joint1, joint2]  # Joint names, in order
    kp: [100.0, 100.0]  # P gain per joint
    ki: [50.0, 50.0]  # I gain per joint
    kd: [100.0, 100.0]  # D gain per joint
