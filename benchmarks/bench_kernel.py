"""The one step against the frozen pre-refactor kernel and LSODA, side by side in ONE run.

Throughput is trajectory-seconds per second (dt = 1 ms, 120 rpm / 245 kN, stick-slip,
stochastic Table 3, R realizations side by side), measured interleaved (A, B, A, B, ...)
and best-of-N so that a loaded machine hurts both alike. Both wall time and CPU time
(``time.process_time``: what this process got of the core) are reported; on a shared
machine the CPU-time figure is the steadier one.

(a) LSODA (``scipy.integrate.solve_ivp``, rtol 1e-6, atol 1e-9) on the same drift, one
    deterministic trajectory (LSODA cannot take the Wiener increments);
(b) the baseline: ``benchmarks/baseline_kernel.py``, the kernel before the SIMD rewrite, frozen, as it
    shipped: its normals drawn by NumPy (``default_rng([seed, g, r])``, PCG64) per realization;
(c) the step: :func:`drill_twin.core.batch.run_batch` (the one step every path runs: explicit
    AVX-512 vectors with fused multiply-adds, its counter-based normals drawn in the step);
    accuracy: (b) rerun with the very same normals as (c) (drawn in Python from the same
    streams), and the largest severity difference reported (the target: within 1e-6);
(d) where (c)'s time goes: the compiled step alone with the normals drawn in it, handed to it,
    or none, and each generator's normals alone;
(e) a plug-in law at 100 Hz (``drill_twin.plugins.example_pi``, the stiff PI) against the
    built-in sampled stiff PI, one stochastic map point (det run + R realizations); and a plug-in
    whose law costs nothing (it holds the torque), which is the plug-in machinery's own overhead;
(f) the paper-scale map (17 x 21 points x (400 + 1) runs x 150 s) extrapolated on 2 cores
    from (c)'s single-core CPU-time throughput (ideal scaling: 2 x one core).

    .venv/bin/python benchmarks/bench_kernel.py [--realizations 128] [--seconds 2] [--repeat 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import cpu_description  # noqa: E402

import baseline_kernel as old  # noqa: E402

from drill_twin.config import TABLE3, load_twin_config  # noqa: E402
from drill_twin.core import step  # noqa: E402
from drill_twin.core.batch import deterministic_run, drive_mode, realization_rng, run_batch  # noqa: E402
from drill_twin.core.plant import make_dynamics  # noqa: E402

PAPER_TRAJ_S = 17 * 21 * 401 * 150.0


def _cfg(continuous: bool):
    return load_twin_config(overrides={"strategy": "stiff", "set_speed_rpm": 120.0, "wob_kn": 245.0},
                            continuous=continuous)


def _best(fns: dict, repeat: int) -> dict[str, tuple[float, float]]:
    """{name: (best wall [s], best cpu [s])}, calls interleaved."""
    best = {k: [np.inf, np.inf] for k in fns}
    for _ in range(repeat):
        for k, fn in fns.items():
            w0, c0 = time.perf_counter(), time.process_time()
            fn()
            best[k][0] = min(best[k][0], time.perf_counter() - w0)
            best[k][1] = min(best[k][1], time.process_time() - c0)
    return {k: (v[0], v[1]) for k, v in best.items()}


def bench_lsoda(seconds: float) -> tuple[float, float]:
    from scipy.integrate import solve_ivp

    cfg = _cfg(True)
    plant = make_dynamics(cfg)
    x0 = plant.rest_state()

    def go():
        sol = solve_ivp(lambda t, x: plant.rhs(x, cfg.wob_n), (0.0, seconds), x0, method="LSODA", rtol=1e-6, atol=1e-9)
        assert sol.success, sol.message

    go()
    (w, c), = _best({"lsoda": go}, 2).values()
    return seconds / w, seconds / c


def _numpy_rng(seed: int, g: int, r: int) -> np.random.Generator:
    """The stream the baseline kernel shipped with (NumPy PCG64 per realization)."""
    return np.random.default_rng([seed, g, r])


def bench_batch(continuous: bool, R: int, seconds: float, repeat: int) -> dict[str, tuple[float, float]]:
    cfg = _cfg(continuous)
    x0 = deterministic_run(cfg, 10.0).x_final[:, 0]
    s = replace(cfg, stochastic=TABLE3)
    fns = {
        "baseline kernel": lambda: old.run_batch(s, seconds, x0, [_numpy_rng(0, 0, r) for r in range(R)]),
        "the step (run_batch)": lambda: run_batch(s, seconds, x0, [realization_rng(0, 0, r) for r in range(R)]),
    }
    a = old.run_batch(s, seconds, x0, [realization_rng(0, 0, r) for r in range(R)])  # the same draws as the step's
    b = fns["the step (run_batch)"]()
    dsev = float(np.max(np.abs(a.severity - b.severity)))
    t = _best(fns, repeat)
    out = {k: (R * seconds / w, R * seconds / c) for k, (w, c) in t.items()}
    out["_dsev"] = (dsev, dsev)
    return out


def bench_parts(R: int, seconds: float, repeat: int) -> dict[str, float]:
    """ns per step per realization (CPU time): the compiled step drawing its normals, handed them, without
    noise; each generator's normals alone."""
    cfg = replace(_cfg(False), stochastic=TABLE3)
    x0 = deterministic_run(replace(cfg, stochastic=None), 10.0).x_final[:, 0]
    mode, period = drive_mode(cfg)
    cm = step.compile_twin(cfg, period)
    m = int(round(seconds / period))
    z = np.random.default_rng(0).standard_normal((R, m * cm.n_sub))
    cc = step.controller_coeffs(cfg)
    streams = np.array([realization_rng(0, 0, r).words() for r in range(R)], dtype=np.uint64)

    def kern(zz, st=None):
        x = np.tile(x0[:, None], (1, R))
        step.advance(cm, x, cfg.wob_n, m, mode=mode, cc=cc, normals=zz, streams=None if st is None else st.copy())

    gens = [np.random.default_rng([0, 0, r]) for r in range(R)]
    counter = [realization_rng(0, 0, r) for r in range(R)]
    buf = np.empty((R, m * cm.n_sub))

    def draws(gs):
        for r, g in enumerate(gs):
            g.standard_normal(out=buf[r])

    kern(z)
    kern(None, streams)
    kern(None)
    fns = {"step, normals drawn in the step": lambda: kern(None, streams),
           "step, normals handed to it": lambda: kern(z),
           "step, deterministic": lambda: kern(None),
           "NumPy PCG64 normals alone": lambda: draws(gens),
           "counter-based normals alone (Python)": lambda: draws(counter)}
    t = _best(fns, repeat)
    n = R * m * cm.n_sub
    return {k: c / n * 1e9 for k, (w, c) in t.items()}


_HOLD_LAW = """def make_law(cfg):
    def law(w_top, torque_top, t_s, state):
        return torque_top  # holds the torque it was given: a law that costs nothing
    return law
"""


def bench_plugin(R: int, seconds: float, repeat: int) -> dict[str, float]:
    import tempfile

    from drill_twin.maps import MapSpec, compute_point

    kw = dict(rpm=(120.0,), wob_kn=(245.0,), stochastic=TABLE3, realizations=R, duration_s=seconds,
              window_s=seconds / 2, control_rate_hz=100.0)
    a = MapSpec(controller="stiff", **kw)
    b = MapSpec(controller="plugin:drill_twin.plugins.example_pi:make_law", **kw)
    pa, pb = compute_point(a, 0), compute_point(b, 0)
    assert pa.severities == pb.severities and pa.det_severity == pb.det_severity, "plug-in copy differs"
    with tempfile.TemporaryDirectory() as tmp:
        hold = Path(tmp) / "hold_law.py"
        hold.write_text(_HOLD_LAW)
        c = MapSpec(controller=f"plugin:{hold}:make_law", **kw)
        compute_point(c, 0)
        t = _best({"built-in stiff PI": lambda: compute_point(a, 0),
                   "plug-in (example_pi)": lambda: compute_point(b, 0),
                   "plug-in law that costs nothing": lambda: compute_point(c, 0)}, repeat)
    return {k: c for k, (w, c) in t.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realizations", type=int, default=128)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--plugin-realizations", type=int, default=400)
    ap.add_argument("--plugin-seconds", type=float, default=10.0)
    a = ap.parse_args(argv)
    R, T = a.realizations, a.seconds
    lw, lc = bench_lsoda(T)
    print(f"# cpu: {cpu_description()}")
    print(f"# one step vs baseline kernel vs LSODA (R = {R}, {T:g} s per trajectory, best of {a.repeat}, interleaved)")
    print(f"{'path':34s} {'traj-s/wall-s':>14s} {'traj-s/cpu-s':>13s} {'vs baseline (cpu)':>18s} {'vs LSODA (cpu)':>15s}")
    print(f"{'LSODA (deterministic, 1 traj)':34s} {lw:14.0f} {lc:13.0f} {'':>18s} {1.0:15.1f}")
    for cont in (False, True):
        res = bench_batch(cont, R, T, a.repeat)
        dsev = res.pop("_dsev")[0]
        base = res["baseline kernel"][1]
        for k, (w, c) in res.items():
            label = f"{k}, {'continuous' if cont else 'sampled 100 Hz'}"
            print(f"{label:34s} {w:14.0f} {c:13.0f} {c / base:18.2f} {c / lc:15.0f}")
        print(f"  (same draws: max |severity - baseline's| = {dsev:.1e}; "
              f"within 1e-6 of the baseline's: {dsev <= 1e-6})")
        if not cont:
            sampled = res["the step (run_batch)"][1]
    print("\n# where the step's time goes (CPU ns per step per realization)")
    for k, v in bench_parts(R, T, a.repeat).items():
        print(f"{k:34s} {v:8.1f}")
    print(f"\n# plug-in law at 100 Hz, one stochastic map point (R = {a.plugin_realizations}, {a.plugin_seconds:g} s)")
    pl = bench_plugin(a.plugin_realizations, a.plugin_seconds, max(3, a.repeat))
    for k, v in pl.items():
        print(f"{k:34s} {v:8.3f} cpu-s")
    base = pl["built-in stiff PI"]
    print(f"plug-in / built-in: {pl['plug-in (example_pi)'] / base:.2f}x with example_pi, "
          f"{pl['plug-in law that costs nothing'] / base:.2f}x the plug-in machinery alone (target < 1.5x)")
    est = PAPER_TRAJ_S / (2 * sampled)
    print(f"\n# paper-scale map (17 x 21 x 401 runs x 150 s = {PAPER_TRAJ_S:.3g} traj-s) on 2 cores, from the step's "
          f"single-core CPU-time throughput ({sampled:.0f} traj-s/s), ideal 2x: {est / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
