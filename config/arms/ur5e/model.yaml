/**:
  ros__parameters:
    model_urdf: ur5e.urdf
