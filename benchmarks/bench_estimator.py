"""Can the live twin keep up with a rig? The estimator at 100 Hz on one core, as a ratio to real time.

Feeds :class:`drill_twin.core.estimation.EnsembleEstimator` the surface samples of a plant run
(stochastic Table 3, stiff, 120 rpm, 245 kN, the rock 20 % stronger than the model's: stick-slip)
and times ``--seconds`` of them, one process pinned to one core, BLAS on one thread. Prints,
for each ensemble size, the simulated seconds per wall second (the real-time factor: above 1
keeps up) for the filter and for the open-loop forecast alone (the same members, no update:
the step's share), the ratio of the two, and the worst single sample against the 10 ms period.

    .venv/bin/python benchmarks/bench_estimator.py [--members 64 128 256] [--seconds 20] [--repeat 3]
    .venv/bin/python benchmarks/bench_estimator.py --accuracy   # the test cases' figures (about a minute)
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core: before numpy loads
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
try:
    from timing import cpu_description  # noqa: E402
except ImportError:  # an older timing.py
    def cpu_description() -> str:
        import platform

        return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"

from drill_twin.config import TABLE3, twin_config  # noqa: E402
from drill_twin.core.estimation import EnsembleEstimator, EstimatorConfig  # noqa: E402
from drill_twin.core.simulate import simulate  # noqa: E402

PERIOD_S = 0.01
JOIN_S = 20.0


def run(tr, members: int, seconds: float, open_loop: bool) -> tuple[float, float]:
    """(wall seconds for ``seconds`` of samples, worst single sample [s])."""
    cfg = replace(twin_config({"stochastic": True}), stochastic=TABLE3)
    est = EnsembleEstimator(cfg, EstimatorConfig(members=members), PERIOD_S)
    k0 = int(round(JOIN_S / PERIOD_S))
    n = int(round(seconds / PERIOD_S))
    u = tr.torque_top[k0 + 1: k0 + 1 + n].astype(float)
    w = tr.w_top[k0 + 1: k0 + 1 + n].astype(float)
    worst = 0.0
    t0 = time.perf_counter()
    for k in range(n):
        s0 = time.perf_counter()
        est.step(float(u[k]), None if open_loop else float(w[k]))
        worst = max(worst, time.perf_counter() - s0)
    return time.perf_counter() - t0, worst


def accuracy() -> None:
    """The figures test/test_estimation.py judges: the plant 110 s, the estimator joining at 20 s, judged from 50 s."""
    from drill_twin.core.severity import severity

    cfg = replace(twin_config({"stochastic": True, "seed": 3}), stochastic=TABLE3)
    print(f"{'truth':>22} {'':>9} {'RMS [rad/s]':>12} {'within 2 std':>13} {'severity est/truth':>19} {'rock x':>7}")
    for name, rock, law in (("exact model", 1.0, "eq5"), ("rock x 0.8", 0.8, "eq5"), ("rock x 1.2", 1.2, "eq5"),
                            ("Stribeck, Eq. 5 model", 1.0, "stribeck")):
        tcfg = replace(cfg, stochastic=replace(TABLE3, a0m=TABLE3.a0m * rock), bitrock=replace(cfg.bitrock, law=law))
        tr = simulate(tcfg, 110.0, start="spinup", seed=3)
        true_sev = severity(tr.t, tr.w_bit, cfg.omega_set, 60.0)
        for open_loop in (False, True):
            est = EnsembleEstimator(cfg, EstimatorConfig(), PERIOD_S)
            rows = []
            for k in range(int(round(JOIN_S / PERIOD_S)) + 1, tr.t.size):
                e = est.step(float(tr.torque_top[k]), None if open_loop else float(tr.w_top[k]))
                rows.append((tr.t[k], e.bit_speed_rad_s, e.bit_speed_std_rad_s, e.severity, tr.w_bit[k]))
            r = np.array(rows)
            m = r[:, 0] >= JOIN_S + 30.0 - 1e-9
            err = r[m, 1] - r[m, 4]
            print(f"{name:>22} {'open loop' if open_loop else 'filter':>9} {np.sqrt(np.mean(err ** 2)):>12.2f} "
                  f"{100 * np.mean(np.abs(err) <= 2 * r[m, 2]):>12.1f}% {r[-1, 3]:>9.3f} / {true_sev:<7.3f} "
                  f"{est.estimate().rock_factor:>7.3f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, nargs="+", default=[64, 128, 256])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds of samples timed per run")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    ap.add_argument("--accuracy", action="store_true", help="print the test cases' accuracy instead of timing")
    a = ap.parse_args()
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        pinned = "pinned to one core"
    except (AttributeError, OSError):
        pinned = "not pinned (no sched_setaffinity)"
    print(f"CPU: {cpu_description()}; {pinned}; load average {os.getloadavg()[0]:.1f}")
    if a.accuracy:
        accuracy()
        return 0
    cfg = replace(twin_config({"stochastic": True}), stochastic=replace(TABLE3, a0m=TABLE3.a0m * 1.2))
    tr = simulate(cfg, JOIN_S + a.seconds + 1.0, start="spinup", seed=3)
    run(tr, 8, 0.5, False)  # compile or load the kernels outside the timing
    print(f"{'members':>8} {'filter x real time':>19} {'forecast x real time':>21} {'filter / forecast':>18} "
          f"{'worst sample [ms]':>18}")
    for m in a.members:
        f = min((run(tr, m, a.seconds, False) for _ in range(max(1, a.repeat))), key=lambda r: r[0])
        o = min((run(tr, m, a.seconds, True) for _ in range(max(1, a.repeat))), key=lambda r: r[0])
        print(f"{m:>8} {a.seconds / f[0]:>19.1f} {a.seconds / o[0]:>21.1f} {f[0] / o[0]:>18.2f} "
              f"{1e3 * f[1]:>18.2f}")
    print(f"(real time at 100 Hz needs > 1; one sample must fit in {1e3 * PERIOD_S:g} ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
