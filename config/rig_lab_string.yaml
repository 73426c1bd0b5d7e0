# A laboratory torsional test rig as a "string" (read by drill_twin.config.load_string_config):
# a thin steel shaft and a lower disk that rubs on a brake pad (the "bit"). The motor and its
# flywheel are the top inertia, ir_kg_m2, set in config/rig_lab.yaml. SI units.
# It matches the synthetic rig of bags/make_rig_log.py (shaft 22.9 N m/rad, disk 0.12 kg m^2).
shear_modulus_pa: 85.3e9      # steel
density_kg_m3: 7850.0
bit_radius_m: 0.025           # effective radius of the brake pad's contact
rayleigh_alpha_per_s: 0.0     # no damping to ground (the motor's inertia must not be braked by it)
rayleigh_beta_s: 0.00655      # C = beta K: the shaft's own damping, 0.15 N m s/rad on 22.9 N m/rad
lumping: node
sections:
  - name: thin shaft 8 mm
    do_m: 0.008
    di_m: 0.0
    length_m: 1.5
    elements: 1               # one element: the shaft's own inertia (5e-6 kg m^2) is negligible
bit:                          # the lower disk, lumped into the shaft's lower node
  do_m: 0.25
  di_m: 0.0
  length_m: 0.0399            # 0.12 kg m^2
