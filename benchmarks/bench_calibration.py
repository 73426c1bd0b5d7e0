"""Speed of calibrating a 10-minute 50 Hz log pair end to end.

Run: ``.venv/bin/python benchmarks/bench_calibration.py [--minutes 10] [--repeat 3]``.

The log pair is made first (not timed) the way bags/make_sample_bags.py makes the sample
logs (stochastic twin, Tables 2 and 3, 120 rpm, 245 / 191 kN, sensor noise), written as
rosbag2 MCAP. Then, best of ``--repeat``, side by side in this one process (the machines
are shared and noisy):

* ``drill-twin calibrate`` end to end (in-process ``main``: read both bags, check, fit,
  write the params file), and with ``--report`` (three figures + summary);
* its parts: reading the two bags (``read_float_series``) and the calibration math
  (``calibrate`` on arrays already in memory), with each part's share of the total.

``--scatter N`` instead runs the recovery study behind the tests' tolerances: N seeded
log pairs of ``--minutes`` each (seeds 0..N-1 as in the tests' generator), calibrated,
and each parameter's error against the truth (Tables 2 and 3; a0 against a0m) printed
as min / mean / max, with the MLE's mean asymptotic 1 sigma for nu1 and nu2.
"""

from __future__ import annotations

import argparse
import sys
import contextlib
import importlib.util
import io
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import best_of, cpu_description  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def scatter(gen, n: int, minutes: float) -> None:
    import numpy as np

    from drill_twin.config import TABLE3, BitRockParams
    from drill_twin.core.bitrock import friction_shape
    from drill_twin.calibration import calibrate, prepare_log

    truth = {"a0": TABLE3.a0m, "a1": 0.4687, "a2": 8.0031, "a3": 4.2250, "nu1": TABLE3.nu1, "nu2": TABLE3.nu2,
             "a0m": TABLE3.a0m}
    rows: dict[str, list[float]] = {k: [] for k in (*truth, "curve_max", "curve_mean", "nu1_std", "nu2_std")}
    w = np.linspace(1.0, 25.0, 300)
    for seed in range(n):
        logs = []
        for name, wob, sd in (("stick-slip", 245.0, 2 * seed), ("steady", 191.0, 2 * seed + 1)):
            s = gen.make_log(wob, sd, minutes * 60.0)
            (t, bw), (_, tob) = s["dmm/bit_speed"], s["dmm/tob"]
            logs.append(prepare_log(name, t * 1e-9, bw, t * 1e-9, tob, wob_n=wob * 1e3))
        r = calibrate(*logs, 0.108, omega_rad_s=4 * np.pi)
        b, sp = r.deterministic.bitrock, r.stochastic.params
        got = {"a0": b.a0, "a1": b.a1, "a2": b.a2, "a3": b.a3, "nu1": sp.nu1, "nu2": sp.nu2, "a0m": sp.a0m}
        for k, v in got.items():
            rows[k].append(100 * (v / truth[k] - 1))
        err = b.a0 * friction_shape(w, b) / (TABLE3.a0m * friction_shape(w, BitRockParams())) - 1
        rows["curve_max"].append(100 * float(np.max(np.abs(err))))
        rows["curve_mean"].append(100 * float(np.mean(err)))
        rows["nu1_std"].append(100 * r.stochastic.nu1_std / sp.nu1)
        rows["nu2_std"].append(100 * r.stochastic.nu2_std / sp.nu2)
    print(f"# cpu: {cpu_description()}")
    print(f"recovery over {n} seeded log pairs of {minutes:g} min (error vs truth, %: min / mean / max)")
    for k, v in rows.items():
        print(f"  {k:11s} {min(v):7.2f} {np.mean(v):7.2f} {max(v):7.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scatter", type=int, default=0, metavar="N", help="run the recovery study instead")
    args = ap.parse_args()

    from drill_twin import topics
    from drill_twin.cli import main as cli
    from drill_twin.cli.calibrate import read_log
    from drill_twin.calibration import calibrate
    from drill_twin.io.bags import read_float_series, write_float_bag

    spec = importlib.util.spec_from_file_location("make_sample_bags", ROOT / "bags" / "make_sample_bags.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)  # type: ignore[union-attr]
    if args.scatter:
        scatter(gen, args.scatter, args.minutes)
        return

    dur = args.minutes * 60.0
    with tempfile.TemporaryDirectory(prefix="bench_cal_") as tmpd:
        tmp = Path(tmpd)
        t0 = time.perf_counter()
        ss = write_float_bag(tmp / "ss", gen.make_log(245.0, 31, dur))
        st = write_float_bag(tmp / "st", gen.make_log(191.0, 32, dur))
        n_msgs = sum(len(s) for b in (ss, st) for s in read_float_series(b).values())
        size = sum(p.stat().st_size for p in tmp.rglob("*") if p.is_file())
        print(f"log pair: 2 x {args.minutes:g} min at 50 Hz, {n_msgs} messages, {size / 1e6:.1f} MB "
              f"(made in {time.perf_counter() - t0:.1f} s, not timed)")

        argv = ["calibrate", "--stick-slip", str(ss), "--steady", str(st), "--out", str(tmp / "c.yaml")]

        def run(extra: list[str]) -> int:
            with contextlib.redirect_stdout(io.StringIO()):
                return cli(argv + extra)

        t_cli, rc = best_of(lambda: run([]), args.repeat)
        assert rc == 0
        t_rep, rc = best_of(lambda: run(["--report", str(tmp / "report")]), args.repeat)
        assert rc == 0
        names = [topics.BIT_SPEED, topics.TOB, topics.WOB]
        t_read, _ = best_of(lambda: [read_float_series(b, names) for b in (ss, st)], args.repeat)

        class A:  # the CLI's defaults
            bit_speed_topic, tob_topic, wob_topic = topics.BIT_SPEED, topics.TOB, None
            bit_speed_unit, tob_unit, wob_unit = "rad/s", "N.m", "N"
            nan, min_samples, sample_rate_hz, skip_s = "refuse", 500, None, 0.0
            sign, tob_sign = "auto", "+1"

        logs = [read_log(str(b), k, A, None) for b, k in ((ss, "stick-slip"), (st, "steady"))]
        t_fit, res = best_of(lambda: calibrate(*logs, 0.108), args.repeat)

    print(f"{'calibrate end to end (read, check, fit, write yaml)':55s}{t_cli:8.3f} s   "
          f"{n_msgs / t_cli:10.0f} msgs/s")
    print(f"{'  ... with --report (figures; simulates the twin 4 x the log)':55s}{t_rep:8.3f} s   ({t_rep / t_cli:.1f}x)")
    print(f"{'  part: read both bags (read_float_series)':55s}{t_read:8.3f} s   ({100 * t_read / t_cli:.0f} %)")
    print(f"{'  part: calibration math (calibrate on arrays)':55s}{t_fit:8.3f} s   ({100 * t_fit / t_cli:.0f} %)")
    sp = res.stochastic.params  # type: ignore[union-attr]
    print(f"result: a0 {res.deterministic.bitrock.a0:.4f}, nu1 {sp.nu1:.4f}, nu2 {sp.nu2:.5f}, a0m {sp.a0m:.4f}")
    law_fits(args.repeat)


def law_fits(repeat: int) -> None:
    """The law fit on the shipped lab-rig log's stick-slip window: the previous method (bounded
    least squares of Eq. 5 from 4 fixed starts) against the global search (differential evolution
    + 32 Sobol least-squares starts), per law, side by side: time and relative residual."""
    import numpy as np
    from scipy.optimize import least_squares

    from drill_twin.config import BitRockParams
    from drill_twin.core.bitrock import LAW_BOUNDS, bit_torque
    from drill_twin.calibration import bin_tob, fit_law, prepare_log

    cols = np.genfromtxt(ROOT / "bags" / "rig_lab_log.csv", delimiter=",", skip_header=1)
    t, w, tob, wob = cols[:, 0] * 1e-3, cols[:, 1] * np.pi / 30, cols[:, 2], cols[:, 3]
    log = prepare_log("rig", t, w, t, tob, t_wob_s=t, wob_series_n=wob, window_s=(20.0, 40.0))
    bins = bin_tob(log.bit_speed_rad_s, log.tob_nm, min_speed_rad_s=0.02 * np.pi)
    lo, hi = (np.array(b) for b in zip(*LAW_BOUNDS["eq5"]))
    y = bins.tob_nm

    def old() -> float:  # the previous fit_bitrock: 4 starts, Table 2 first
        best = None
        for x0 in ((0.2290, 0.4687, 8.0031, 4.2250), (0.3, 1.0, 2.0, 1.0), (0.5, 3.0, 10.0, 8.0), (1.0, 0.2, 1.0, 0.2)):
            f = lambda x: (np.asarray(bit_torque(bins.w_rad_s, log.wob_n, 0.025, BitRockParams(*x))) - y) / y.mean()  # noqa: E731
            sol = least_squares(f, np.array(x0), bounds=(lo, hi), method="trf", x_scale="jac", max_nfev=2000)
            best = sol if best is None or sol.cost < best.cost else best
        return float(np.sqrt(2 * best.cost / y.size))

    t_old, rms_old = best_of(old, repeat)
    print(f"law fit on the lab-rig log (bags/rig_lab_log.csv, 20-40 s, {y.size} intervals), best of {repeat}:")
    print(f"  {'eq5, 4-start least squares (previous)':44s}{t_old:8.3f} s   residual {100 * rms_old:6.2f} %")
    for law in ("eq5", "stribeck", "linear"):
        t_new, fit = best_of(lambda: fit_law(bins, log.wob_n, 0.025, law), repeat)
        flag = "" if fit.honest else "  (on a bound: refused)"
        print(f"  {law + ', global search':44s}{t_new:8.3f} s   residual {100 * fit.rms_rel:6.2f} %   "
              f"({t_new / t_old:.1f}x the previous){flag}")


if __name__ == "__main__":
    main()
