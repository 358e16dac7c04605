"""Controllers of Wu, Cen & Ho (Appl. Sci. 2022, 12, 9605) for a dual-axis arm, and ROS 2 nodes."""
