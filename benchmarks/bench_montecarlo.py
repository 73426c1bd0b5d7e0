"""Monte Carlo throughput, side by side: LSODA, the plain core, the numba batch kernel.

Throughput is trajectory-seconds simulated per wall-second (dt = 1 ms, the paper's
continuous stiff controller, 120 rpm / 245 kN, stick-slip). Measured in one run:

(a) scipy ``solve_ivp(method="LSODA")`` per trajectory (deterministic: LSODA cannot take
    the Wiener increments; rtol 1e-6, atol 1e-9), the usual baseline;
(b) the plain single-trajectory core (``simulate``, stochastic Table 3);
(c) the batch kernel in one process (R realizations side by side);
(d) the batch kernel in W processes at once (``--workers``, default: all cores);
plus the kernel's compile cost (fresh numba cache) against a cached start, and the
extrapolated wall time of a paper-scale stochastic map (17 x 21 grid, 400
realizations, 150 s) from (d).

    .venv/bin/python benchmarks/bench_montecarlo.py [--seconds 20] [--realizations 400] [--workers 2]
    .venv/bin/python benchmarks/bench_montecarlo.py --accuracy   # fast vs plain differences
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace

import numpy as np

from drill_twin.config import TABLE3, TABLE4, load_twin_config
from drill_twin.core.batch import deterministic_run, realization_rng, run_batch
from drill_twin.core.simulate import simulate
from drill_twin.core.plant import make_dynamics

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from timing import cpu_description  # noqa: E402


def _cfg():
    return load_twin_config(overrides={"strategy": "stiff", "set_speed_rpm": 120.0, "wob_kn": 245.0}, continuous=True)


def _timed(fn):
    """(wall s, CPU s of this process) of fn()."""
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def bench_lsoda(seconds: float) -> tuple[float, float]:
    from scipy.integrate import solve_ivp

    cfg = _cfg()
    plant = make_dynamics(cfg)
    x0 = plant.rest_state()

    def go():
        sol = solve_ivp(lambda t, x: plant.rhs(x, cfg.wob_n), (0.0, seconds), x0, method="LSODA",
                        rtol=1e-6, atol=1e-9)
        assert sol.success, sol.message

    wall, cpu = _timed(go)
    return seconds / wall, seconds / cpu


def bench_plain(seconds: float) -> tuple[float, float]:
    cfg = replace(_cfg(), stochastic=TABLE3)
    x0 = deterministic_run(cfg, 10.0).x_final[:, 0]
    wall, cpu = _timed(lambda: simulate(cfg, seconds, x0=x0, seed=[0, 0, 0]))
    return seconds / wall, seconds / cpu


def _batch_job(args: tuple[float, int, int]) -> tuple[float, float, float]:
    seconds, R, worker = args
    cfg = replace(_cfg(), stochastic=TABLE3)
    x0 = deterministic_run(cfg, 10.0).x_final[:, 0]
    run_batch(cfg, 1.0, x0, [realization_rng(9, worker, r) for r in range(4)])  # load the cache
    t0, c0 = time.perf_counter(), time.process_time()
    run_batch(cfg, seconds, x0, [realization_rng(0, worker, r) for r in range(R)])
    return t0, time.perf_counter(), time.process_time() - c0


def bench_batch(seconds: float, R: int, workers: int) -> tuple[float, float]:
    """(traj-s per wall-second, traj-s per CPU-second) over all workers."""
    if workers == 1:
        t0, t1, cpu = _batch_job((seconds, R, 0))
        return R * seconds / (t1 - t0), R * seconds / cpu
    with mp.get_context("spawn").Pool(workers) as pool:
        spans = pool.map(_batch_job, [(seconds, R, w) for w in range(workers)])
    # all the work over the span from the first start to the last end (conservative;
    # perf_counter is the system-wide monotonic clock, so the spans are comparable)
    work = workers * R * seconds
    return work / (max(s[1] for s in spans) - min(s[0] for s in spans)), work / sum(s[2] for s in spans)


_COMPILE = """
import time
t0 = time.perf_counter()
from drill_twin.config import load_twin_config
from drill_twin.core.batch import deterministic_run
cfg = load_twin_config(continuous=True)
t1 = time.perf_counter()
deterministic_run(cfg, 0.05)
print(time.perf_counter() - t1)
"""


def bench_compile() -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        first = float(subprocess.run([sys.executable, "-c", _COMPILE], env=env, capture_output=True, text=True,
                                     check=True).stdout.split()[-1])
        cached = float(subprocess.run([sys.executable, "-c", _COMPILE], env=env, capture_output=True, text=True,
                                      check=True).stdout.split()[-1])
    return first, cached


def accuracy(seconds: float = 150.0) -> None:
    """Fast kernel vs plain ``simulate`` per configuration: severity and final-state differences."""
    cases = [("stiff", None, 0.0, 245.0), ("stiff", None, 0.0, 191.0), ("softspeed", None, 0.0, 245.0),
             ("ztorque", None, 0.0, 245.0), ("stiff", None, 30e3, 245.0), ("stiff", 100.0, 0.0, 245.0),
             ("ztorque", 100.0, 0.0, 245.0)]
    print(f"fast vs plain, {seconds:g} s runs (severity: relative / absolute; state: max relative, scale >= 1)")
    for strat, rate, lim, wob in cases:
        over = {"strategy": strat, "wob_kn": wob, "torque_limit_nm": lim}
        if rate:
            over["control_rate_hz"] = rate
        cfg = load_twin_config(overrides=over, continuous=rate is None)
        p, f = simulate(cfg, seconds), deterministic_run(cfg, seconds)
        _report(f"{strat:9s} {'continuous' if rate is None else f'{rate:g} Hz':10s} limit {lim:6g} {wob:g} kN",
                p.severity, f.severity[0], p.x_final, f.x_final[:, 0])
    cfg = _cfg()
    x0 = deterministic_run(cfg, seconds).x_final[:, 0]
    for name, tab in (("table3", TABLE3), ("table4", TABLE4)):
        sc = replace(cfg, stochastic=tab)
        f = run_batch(sc, seconds, x0, [realization_rng(0, 0, r) for r in range(3)])
        for r in range(3):
            p = simulate(sc, seconds, x0=x0, seed=[0, 0, r])
            _report(f"stiff stochastic {name} realization {r}", p.severity, f.severity[r], p.x_final, f.x_final[:, r])


def _report(label: str, sp: float, sf: float, xp: np.ndarray, xf: np.ndarray) -> None:
    ds = abs(sf - sp)
    dx = np.max(np.abs(xf - xp) / np.maximum(np.abs(xp), 1.0))
    print(f"  {label:45s} SSS {sp:.6g}: {ds / abs(sp):.1e} / {ds:.1e}; state {dx:.1e}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per trajectory")
    ap.add_argument("--realizations", type=int, default=400)
    ap.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0)))
    ap.add_argument("--accuracy", action="store_true", help="only print fast-vs-plain differences (150 s runs)")
    args = ap.parse_args()
    if args.accuracy:
        accuracy()
        return 0
    cores = len(os.sched_getaffinity(0))
    print(f"machine: {cpu_description()}, load average {os.getloadavg()[0]:.2f} at start")
    print("                                              traj-s per wall-s   per CPU-s")
    lsoda = bench_lsoda(args.seconds)
    print(f"(a) LSODA (deterministic), one trajectory  : {lsoda[0]:12.1f} {lsoda[1]:14.1f}")
    plain = bench_plain(args.seconds)
    print(f"(b) plain core (stochastic), one trajectory: {plain[0]:12.1f} {plain[1]:14.1f}")
    one = bench_batch(args.seconds, args.realizations, 1)
    print(f"(c) batch kernel, 1 process, R={args.realizations:<4d}       : {one[0]:12.1f} {one[1]:14.1f}")
    many = bench_batch(args.seconds, args.realizations, args.workers)
    print(f"(d) batch kernel, {args.workers} processes, R={args.realizations:<4d}     : {many[0]:12.1f} {many[1]:14.1f}")
    idle = min(args.workers, cores) * many[1]
    print(f"    wall:  (d)/(a) = {many[0] / lsoda[0]:5.0f}x LSODA, (d)/(b) = {many[0] / plain[0]:5.0f}x plain core, "
          f"(d)/(c) = {many[0] / one[0]:4.2f} from {args.workers} processes")
    print(f"    CPU:   (d)/(a) = {many[1] / lsoda[1]:5.0f}x LSODA, (d)/(b) = {many[1] / plain[1]:5.0f}x plain core per "
          f"CPU-second; {min(args.workers, cores)} idle cores would give {idle:.0f} traj-s/s "
          f"= {idle / lsoda[1]:.0f}x LSODA on one core")
    first, cached = bench_compile()
    print(f"compile: first call {first:.2f} s with an empty numba cache, {cached:.2f} s cached")
    traj_s = 17 * 21 * 400 * 150.0
    print(f"paper-scale stochastic map (17 x 21 x 400 x 150 s = {traj_s:.3g} traj-s), extrapolated: "
          f"{traj_s / many[0] / 60:.1f} min at (d)'s measured wall rate, {traj_s / idle / 60:.1f} min on idle cores")
    print(f"load average {os.getloadavg()[0]:.2f} at end (other processes share these cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
