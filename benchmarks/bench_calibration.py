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
from timing import best_of  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def scatter(gen, n: int, minutes: float) -> None:
    import numpy as np

    from drill_twin.config import TABLE3, BitRockParams
    from drill_twin.core.bitrock import friction_shape
    from drill_twin.core.calibration import calibrate, prepare_log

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
    from drill_twin.core.calibration import calibrate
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

        logs = [read_log(str(b), k, A, None) for b, k in ((ss, "stick-slip"), (st, "steady"))]
        t_fit, res = best_of(lambda: calibrate(*logs, 0.108), args.repeat)

    print(f"{'calibrate end to end (read, check, fit, write yaml)':55s}{t_cli:8.3f} s   "
          f"{n_msgs / t_cli:10.0f} msgs/s")
    print(f"{'  ... with --report (figures; simulates the twin 4 x the log)':55s}{t_rep:8.3f} s   ({t_rep / t_cli:.1f}x)")
    print(f"{'  part: read both bags (read_float_series)':55s}{t_read:8.3f} s   ({100 * t_read / t_cli:.0f} %)")
    print(f"{'  part: calibration math (calibrate on arrays)':55s}{t_fit:8.3f} s   ({100 * t_fit / t_cli:.0f} %)")
    sp = res.stochastic.params  # type: ignore[union-attr]
    print(f"result: a0 {res.deterministic.bitrock.a0:.4f}, nu1 {sp.nu1:.4f}, nu2 {sp.nu2:.5f}, a0m {sp.a0m:.4f}")


if __name__ == "__main__":
    main()
