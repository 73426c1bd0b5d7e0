# Table 4 (severer uncertainty).
nu1: 0.0317   # [s^2/rad^2]
nu2: 0.0167   # [s/rad]
a0m: 0.2290   # [-]
