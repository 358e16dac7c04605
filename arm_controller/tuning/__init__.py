"""Tuning of what the paper leaves open (``arm-tune``): search space, objectives, the optuna loop."""
