# Table 3 (calibrated CP parameters). Any YAML with nu1, nu2, a0m works with --stochastic.
nu1: 0.3220   # [s^2/rad^2]
nu2: 0.0368   # [s/rad]
a0m: 0.2150   # [-]
