# Nominal model M0, C0, G0 of the arm (arm_sim.dynamics.ArmParameters): Table 1 of the paper.
# One '/**' section, shared by the nodes that use a model: the plant (which scales it by
# model_error to make the true arm) and the model-based laws (nftsmc, nftsmc_tde, nftsmc_arbnn).
# The loaders give each config only the fields it has; PID's law uses no model terms. A value in
# a node's own file wins. A key that is not a model field is refused.
# Loaded by arm-experiment, by the per-type controller executables and by the launch file;
# a node started by hand takes it first: --ros-args --params-file model.yaml --params-file plant.yaml
/**:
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
    model_urdf: ""  # URDF of the arm's rigid-body model (a path, or a file name in the package's urdf/); empty: the paper's two-link arm in closed form from the fields above
    model_closed_form: true  # With a URDF of two revolute joints whose M, C and G are the closed form's (checked at load), evaluate that closed form with the URDF's coefficients; false: always the chain's algorithms
