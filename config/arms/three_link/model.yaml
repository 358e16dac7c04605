# The three-link toy arm (docs/arms.md): its model is the URDF's (arm_sim.model), shared by the
# plant (scaled by model_error) and the model-based laws. The closed-form fields (m1 ... g) do not
# apply to a URDF arm and are left out.
/**:
  ros__parameters:
    model_urdf: three_link.urdf  # URDF of the arm (a path, or a file name in the package's urdf/)
