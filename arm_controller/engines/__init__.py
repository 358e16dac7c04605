"""Engines that run a control law against the plant: in process, as a ROS graph, composed, and
their plumbing (processes, domain isolation, up-front budgets, the experiment plan)."""
