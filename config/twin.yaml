# drill_twin parameters: a ROS 2 params file (`--ros-args --params-file config/twin.yaml`)
# that the CLIs read too (`--config config/twin.yaml`). Same keys, same units, same
# defaults as drill_twin/params.py, which documents each one.
/**:
  ros__parameters:
    string_config_file: ""        # "" = the packaged config/drill_string.yaml (Table 1)
    n_pipe_elements: 15
    ir_kg_m2: 900.0               # top-drive inertia: INFERRED (paper does not state it)
    wob_kn: 245.0
    set_speed_rpm: 120.0
    # bit-rock law: eq5 (the paper's, Table 2 below), stribeck or linear
    bitrock_law: eq5
    a0: 0.2290
    a1: 0.4687
    a2: 8.0031
    a3: 4.2250
    # static-friction laws (used when bitrock_law is stribeck or linear)
    mu_s: 0.5
    mu_c: 0.25
    v_s_rad_s: 5.0
    viscous_s_rad: 0.0
    gamma_s_rad: 0.02
    mu_min: 0.2
    sign_eps_rad_s: 0.05
    # coupled stochastic process, Eq. 14-18 / Table 3
    stochastic: false
    nu1: 0.3220
    nu2: 0.0368
    a0m: 0.2150
    seed: 0
    dt_s: 0.001
    control_rate_hz: 100.0
    command_delay_periods: 0      # latency rule: sample k's command applies over period k + this (docs/ros.md)
    dmm_rate_hz: 50.0
    strategy: stiff
    torque_limit_nm: 0.0          # 0 = unlimited (the paper's ideal drive)
    stiff:
      kp: 120000.0
      ki: 120000.0
    softspeed:
      kp: 1860.0
      ki: 611.0
    ztorque:
      kp: 120000.0
      ki: 120000.0
      mobility: 0.25
      hp_tau_s: 20.0
