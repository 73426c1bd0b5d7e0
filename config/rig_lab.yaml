# The twin of a laboratory torsional test rig: a speed-controlled motor with a flywheel,
# a thin steel shaft and a lower disk on a brake pad (bags/make_rig_log.py simulates such a
# rig independently; docs/calibration.md calibrates the twin from its log).
# A ROS 2 params file: `drill-twin calibrate --string config/rig_lab.yaml ...` copies it into
# the calibrated file, and `up --params-file`, `simulate --config`, `severity-map --config`
# run it directly (a relative string_config_file is taken from this file's directory).
/**:
  ros__parameters:
    string_config_file: rig_lab_string.yaml          # shaft + disk, bit radius 0.025 m
    n_pipe_elements: 1          # the shaft is one element
    ir_kg_m2: 1.2               # motor + gearbox (reflected) + upper flywheel
    dt_s: 0.0005                # resolves the pad's slope at rest (Wob R mu_s / sign_eps) on the 0.12 kg m^2 disk
    sign_eps_rad_s: 0.05
    control_rate_hz: 1000.0     # the rig's drive loop
    strategy: stiff
    stiff.kp: 30.0              # N m s/rad: the motor's speed loop, scaled to the rig
    stiff.ki: 60.0              # N m/rad
    set_speed_rpm: 30.0
    wob_kn: 0.7                 # 700 N
