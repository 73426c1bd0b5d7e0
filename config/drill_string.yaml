# Drill string of Lobo, Ritto, Castello & Batou, Table 1 (paper values), SI units.
# Read by drill_twin.config.load_string_config; plant_node's `string_config_file`
# parameter and the CLIs' --string-config point at files of this shape.
shear_modulus_pa: 85.3e9      # G, steel (paper)
density_kg_m3: 7850.0         # rho, steel (paper)
bit_radius_m: 0.108           # half the 8 1/2" bit diameter
rayleigh_alpha_per_s: 0.25    # C = alpha M + beta K (paper's fit, ~12 % on mode 1)
rayleigh_beta_s: 0.01
lumping: node                 # node = paper Eq. 2 (element inertia at its lower node); half = split
sections:                     # top to bottom; element e carries its inertia at node e
  - name: drill pipe 5 1/2"
    do_m: 0.140
    di_m: 0.119
    length_m: 4733.6
    elements: 15              # overridden by the n_pipe_elements parameter
  - name: "BHA 1: HWDP 5 1/2\""
    do_m: 0.140
    di_m: 0.076
    length_m: 171.30
    elements: 1
  - name: "BHA 2: collars, MWD, LWD 6 3/4\""
    do_m: 0.171
    di_m: 0.071
    length_m: 294.90
    elements: 1
bit:                          # inertia lumped into the last node (BHA 2's)
  do_m: 0.216
  di_m: 0.057
  length_m: 0.250
