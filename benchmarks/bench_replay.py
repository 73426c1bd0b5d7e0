#!/usr/bin/env python3
"""Replay of a logged top speed against the controlled run it replays, and the string identification.

    .venv/bin/python benchmarks/bench_replay.py [--repeat 3]

(a) The twin run under its continuous controller (``simulate``, one compiled call per 10 s),
recorded at the log's rate, then replayed from its top speed (``replay_top_speed``: one compiled
call per log sample, node 0 prescribed): wall time of each and the ratio, side by side, for the
lab rig (2 nodes, dt 0.5 ms, 1 kHz log) and the field string (18 nodes, dt 1 ms, 100 Hz log).
(b) ``identify_string`` on the surface log of bags/make_rig_log.py (20 s at 1 kHz): the equation
error alone, and with the output error.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from timing import best_of, cpu_description  # noqa: E402

from drill_twin.config import config_dir, load_twin_config  # noqa: E402
from drill_twin.core.replay import replay_top_speed  # noqa: E402
from drill_twin.core.simulate import simulate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    print(cpu_description())
    cases = (("lab rig (config/rig_lab.yaml), 20 s, 1 kHz log", config_dir() / "rig_lab.yaml", 20.0, 1e-3, {}),
             ("field string (config/twin.yaml), 150 s, 100 Hz log", None, 150.0, 1e-2, {"wob_kn": 245.0}))
    for name, path, dur, rec, over in cases:
        cfg = load_twin_config(path, overrides=over, continuous=True)
        ref = simulate(cfg, 2.0, record_period_s=rec)  # compile
        replay_top_speed(cfg, ref.t, ref.w_top)
        t_sim, ref = best_of(lambda: simulate(cfg, dur, start="spinup", record_period_s=rec), a.repeat)
        t_rep, rp = best_of(lambda: replay_top_speed(cfg, ref.t, ref.w_top, w_bit0_rad_s=0.0, tob0_nm=0.0), a.repeat)
        print(f"(a) {name}: controlled run {t_sim:.3f} s ({dur / t_sim:.0f}x real time), replay {t_rep:.3f} s "
              f"({dur / t_rep:.0f}x real time): replay / run = {t_rep / t_sim:.2f}; severity {ref.severity:.3f} / "
              f"{rp.severity:.3f}")
    spec = importlib.util.spec_from_file_location("make_rig_log", ROOT / "bags" / "make_rig_log.py")
    gen = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(gen)
    from drill_twin.config import BitRockParams
    from drill_twin.calibration.identify import equation_error_fit, identify_string

    cols = gen.make_surface_log()
    t = cols["Time [ms]"] * 1e-3
    m = (t >= 20) & (t < 40)
    k = math.pi / 30
    wt, wb = -cols["Top Speed [rpm]"][m] * k, -cols["Bit Speed [rpm]"][m] * k
    tob, tt = -cols["Torque on Bit [N m]"][m], -cols["Top Torque [N m]"][m]
    law = BitRockParams(law="stribeck", mu_s=0.2776, mu_c=0.04546, v_s_rad_s=3.449, viscous_s_rad=0.008937)
    t_ee, ee = best_of(lambda: equation_error_fit(t[m], wt, wb, tob), a.repeat)
    t_all, idt = best_of(lambda: identify_string(t[m], wt, wb, tob, bitrock=law, wob_n=700.0, r_bit_m=0.025,
                                                 top_torque_nm=tt), a.repeat)
    print(f"(b) identification, 20 s at 1 kHz: equation error {t_ee:.3f} s (k {ee.k:.4g}, J {ee.J:.4g}); "
          f"with output error ({idt.oe.nfev} replays of {idt.oe.segments} segments) and top inertia {t_all:.3f} s "
          f"({t_all / t_ee:.0f}x)")


if __name__ == "__main__":
    main()
