"""The simulated dual-axis arm of Wu, Cen & Ho (Appl. Sci. 2022, 12, 9605), free of ROS."""
