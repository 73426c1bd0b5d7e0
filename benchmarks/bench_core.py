"""Speed of one deterministic 150 s trajectory: the fixed-step core against scipy's LSODA.

Run: ``.venv/bin/python benchmarks/bench_core.py [--repeat 3]``. Everything runs side by
side in this one process (the machines are shared and noisy: compare the ratios). Case:
stiff controller, 120 rpm, 245 kN (stick-slip), continuous control, from rest.
LSODA is run at its default tolerances and at rtol = atol = 1e-8, which is about the
accuracy of the fixed 1 ms Heun step (max bit-speed difference to the core printed).
``simulate`` and the Monte Carlo's ``deterministic_run`` run the one compiled step
(drill_twin/core/step.py); the plain-numpy oracle (test/oracle.py, the pre-0.2 "plain core"
design: Python per step, dense A x) is the baseline of "the plain core at least as fast as now".
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from drill_twin.config import load_twin_config
from drill_twin.core.plant import make_dynamics
from drill_twin.core.simulate import simulate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import best_of, cpu_description  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    cfg = load_twin_config(continuous=True)
    T = a.duration
    rows = []
    t_core, ref = best_of(lambda: simulate(cfg, T), a.repeat)
    rows.append(("simulate: the one step (Heun dt=1 ms, recorded)", t_core, 0.0, ref.severity))
    p = make_dynamics(cfg)
    for label, kw in (("scipy LSODA (default rtol=1e-3)", {}), ("scipy LSODA (rtol=atol=1e-8)", {"rtol": 1e-8, "atol": 1e-8})):
        el, sol = best_of(lambda kw=kw: solve_ivp(lambda t, x: p.rhs(x, cfg.wob_n), (0, T), p.rest_state(),
                                                method="LSODA", t_eval=ref.t, **kw), a.repeat)
        wb = sol.y[p.i_bit_w]
        m = ref.t >= T - 60
        sss = (wb[m].max() - wb[m].min()) / (2 * cfg.omega_set)
        rows.append((label, el, float(np.abs(wb - ref.w_bit).max()), sss))
    # the compiled kernel of the Monte Carlo path (same step, numba), one realization:
    # it keeps only running extrema, so it is compared on severity and final state
    from drill_twin.core.batch import deterministic_run

    t0 = time.perf_counter()
    deterministic_run(cfg, 1.0)
    compile_s = time.perf_counter() - t0
    el, b = best_of(lambda: deterministic_run(cfg, T), a.repeat)
    dx = float(np.abs(b.x_final[p.i_bit_w, 0] - ref.x_final[p.i_bit_w]))
    rows.append(("deterministic_run: the one step, extrema only", el, dx, float(b.severity[0])))
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "test"))
    from oracle import oracle_simulate  # noqa: E402

    el, (t_o, wb_o, _) = best_of(lambda: oracle_simulate(cfg, T), 1)
    m = t_o >= T - 60
    rows.append(("plain-numpy oracle (test/oracle.py), best of 1", el, float(np.abs(wb_o - ref.w_bit).max()),
                 (wb_o[m].max() - wb_o[m].min()) / (2 * cfg.omega_set)))
    print(f"# cpu: {cpu_description()}")
    print(f"one deterministic {T:g} s trajectory, stiff, 120 rpm, 245 kN (best of {a.repeat})")
    print(f"{'path':50s} {'wall [s]':>9s} {'sim-s/wall-s':>13s} {'vs LSODA':>9s} {'max |dw_b| [rad/s]':>19s} {'SSS':>6s}")
    lsoda = rows[1][1]
    for label, el, err, sss in rows:
        print(f"{label:50s} {el:9.3f} {T / el:13.1f} {lsoda / el:8.2f}x {err:19.2e} {sss:6.3f}")
    print(f"(the step: first call {compile_s:.2f} s incl. loading its numba cache; deterministic_run's |dw_b| is at "
          f"the end state)")


if __name__ == "__main__":
    main()
