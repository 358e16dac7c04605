"""Building blocks of the control laws: sliding surface, TDE, RBF network, measured derivatives."""
