"""ROS-layer benchmarks: real-time jitter of the DMM stream, lock-step speed, control-rate choice.

    .venv/bin/python benchmarks/bench_ros.py                 # all three, 60 s real-time run
    .venv/bin/python benchmarks/bench_ros.py --seconds 10    # a quicker look
    .venv/bin/python benchmarks/bench_ros.py --only realtime|lockstep|rates
    # before/after, side by side in one run: the nodes of another tree (e.g. `git archive` of
    # the previous commit unpacked in /tmp/base) against this one, alternated --repeat times
    .venv/bin/python benchmarks/bench_ros.py --baseline /tmp/base --repeat 3 --seconds 20 --sim-seconds 30

- realtime: plant_node (real-time mode) + controller_node as processes; a subscriber in a
  third process (this one) timestamps every ``dmm/bit_speed`` sample on arrival. Period
  jitter = |interval - 20 ms|, p50/p99/max; missed periods = intervals over 1.5 periods
  (counting the periods skipped); max gap in periods. The plant's own publish-side
  figures (from its final report) are printed next to them, with the load average.
- lockstep: ``drill-twin up`` in lock-step for ``--sim-seconds`` of sim time; sim-seconds
  per wall-second at the default control rate (the plant's report: from the handshake to
  the last step).
- rates: offline (no DDS), stiff controller, severity after spin-up (150 s, last 60 s)
  at 245 and 191 kN: continuous (the paper's) vs sampled at 200, 100 and 50 Hz.

DDS stays on loopback: ROS_AUTOMATIC_DISCOVERY_RANGE defaults to LOCALHOST here.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "test"))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))


def _tree_env(tree: Path | None) -> dict[str, str]:
    """Environment that makes child processes import drill_twin from ``tree`` (default: this one)."""
    return {"PYTHONPATH": str(tree or ROOT)}


def bench_realtime(seconds: float, tree: Path | None = None) -> dict:
    from rosutil import RosProbe, start_controller, start_plant

    summary = Path(tempfile.mkdtemp(prefix="bench_ros_")) / "summary.json"
    load0 = os.getloadavg()
    env = _tree_env(tree)
    with RosProbe("bench_probe") as probe:
        bit = probe.collect("dmm/bit_speed", depth=100000)
        with start_plant({"mode": "realtime", "summary_path": str(summary), "wob_kn": 191.0}, env=env) as plant, \
                start_controller({"wob_kn": 191.0}, lockstep=False, env=env):
            probe.spin_until(lambda: len(bit) > 0, 60.0, "the DMM stream")
            probe.spin_for(1.0)  # start-up transient of the processes
            n0 = len(bit)
            probe.spin_for(seconds)
            t = np.array(bit.t[n0:])
            plant.stop(signal.SIGINT)
    rep = json.loads(summary.read_text())
    iv = np.diff(t)
    nominal = 0.02
    jit = np.abs(iv - nominal) * 1e3
    gaps = iv / nominal
    return {
        "seconds": float(t[-1] - t[0]),
        "samples": int(len(t)),
        "rx_jitter_p50_ms": float(np.percentile(jit, 50)),
        "rx_jitter_p99_ms": float(np.percentile(jit, 99)),
        "rx_jitter_max_ms": float(jit.max()),
        "rx_missed_periods": int(sum(int(round(g)) - 1 for g in gaps if g > 1.5)),
        "rx_max_gap_periods": float(gaps.max()),
        "plant_pub_jitter_p50_ms": rep["dmm_jitter_p50_ms"],
        "plant_pub_jitter_p99_ms": rep["dmm_jitter_p99_ms"],
        "plant_pub_jitter_max_ms": rep["dmm_jitter_max_ms"],
        "plant_missed_periods": rep["dmm_missed_periods"],
        "plant_late_commands": rep["late_commands"],
        "plant_watchdog_trips": rep["watchdog_trips"],
        "loadavg_before": load0,
        "loadavg_after": os.getloadavg(),
    }


_LOCKSTEP = """
import json, subprocess, sys
from drill_twin.cli.up import closed_loop
r = closed_loop("stiff", "lockstep", float(sys.argv[1]), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
print(json.dumps({"exit_code": r.exit_code, "report": r.report}))
"""


def bench_lockstep(sim_seconds: float, tree: Path | None = None) -> dict:
    import subprocess

    from rosutil import loopback_env

    load0 = os.getloadavg()
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-c", _LOCKSTEP, repr(float(sim_seconds))], env=loopback_env(_tree_env(tree)),
                         capture_output=True, text=True, check=True, cwd=tree or ROOT)
    wall = time.monotonic() - t0
    r = json.loads(out.stdout.strip().splitlines()[-1])
    rep = r["report"] or {}
    return {
        "sim_seconds": rep.get("sim_time_s"),
        "plant_wall_s": rep.get("wall_s"),
        "sim_s_per_wall_s": rep.get("realtime_factor"),
        "steps_per_wall_s": rep.get("steps", 0) / rep["wall_s"] if rep.get("wall_s") else None,
        "reply_rtt_p50_ms": rep.get("reply_rtt_p50_ms"),
        "reply_rtt_p99_ms": rep.get("reply_rtt_p99_ms"),
        "up_total_wall_s": wall,
        "exit_code": r["exit_code"],
        "loadavg_before": load0,
    }


def bench_rates() -> list[dict]:
    from drill_twin.config import load_twin_config
    from drill_twin.core.controllers import check_sampled_stability
    from drill_twin.core.simulate import simulate
    from drill_twin.errors import BlowUpError

    rows = []
    for rate in (None, 200.0, 100.0, 50.0):
        for wob in (245.0, 191.0):
            ov = {"wob_kn": wob}
            if rate:
                ov["control_rate_hz"] = rate
            cfg = load_twin_config(overrides=ov, continuous=rate is None)
            ratio = 120e3 * (1.0 / rate) / cfg.string.ir_kg_m2 if rate else 0.0
            try:
                sss = simulate(cfg, 150.0, start="spinup").severity
            except BlowUpError:
                sss = math.nan
            rows.append({"control": "continuous" if rate is None else f"{rate:g} Hz", "wob_kn": wob,
                         "kp_dt_over_ir": ratio, "severity": sss,
                         "warning": check_sampled_stability(cfg.controller, cfg.string.ir_kg_m2) or ""})
    return rows


def side_by_side(a: argparse.Namespace) -> int:
    """Baseline tree and this tree, alternated ``--repeat`` times: lock-step speed and real-time jitter."""
    trees = [("before", a.baseline.resolve()), ("after", ROOT)]
    rows: dict[str, list[dict]] = {"before": [], "after": []}
    for i in range(a.repeat):
        for label, tree in trees:
            row: dict = {}
            if a.only in (None, "lockstep"):
                row["lockstep"] = bench_lockstep(a.sim_seconds, tree)
            if a.only in (None, "realtime"):
                row["realtime"] = bench_realtime(a.seconds, tree)
            rows[label].append(row)
            ls, rt = row.get("lockstep"), row.get("realtime")
            parts = [f"run {i + 1} {label:6s} ({tree})"]
            if ls:
                parts.append(f"lock-step {ls['sim_s_per_wall_s']:.1f}x real time (exit {ls['exit_code']})")
            if rt:
                parts.append(f"50 Hz rx jitter p50/p99/max {rt['rx_jitter_p50_ms']:.2f}/{rt['rx_jitter_p99_ms']:.2f}/"
                             f"{rt['rx_jitter_max_ms']:.2f} ms, max gap {rt['rx_max_gap_periods']:.2f} periods, "
                             f"missed {rt['rx_missed_periods']}")
            parts.append(f"load {os.getloadavg()[0]:.2f}")
            print("; ".join(parts), flush=True)
    print("summary (median over runs):")
    for label, _ in trees:
        rs = rows[label]
        line = [f"  {label:6s}"]
        if a.only in (None, "lockstep"):
            line.append(f"lock-step {np.median([r['lockstep']['sim_s_per_wall_s'] for r in rs]):.1f}x real time")
        if a.only in (None, "realtime"):
            line.append(f"rx jitter p99 {np.median([r['realtime']['rx_jitter_p99_ms'] for r in rs]):.2f} ms, "
                        f"max gap {np.median([r['realtime']['rx_max_gap_periods'] for r in rs]):.2f} periods")
        print("; ".join(line))
    print("  json:", json.dumps(rows))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="real-time run length [s] (default 60)")
    ap.add_argument("--sim-seconds", type=float, default=60.0, help="lock-step sim time [s] (default 60)")
    ap.add_argument("--only", choices=("realtime", "lockstep", "rates"), default=None)
    ap.add_argument("--baseline", type=Path, default=None, metavar="DIR",
                    help="also run the nodes of the drill_twin tree in DIR, alternating with this one (before/after)")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each tree (alternated) (default 1)")
    a = ap.parse_args()
    print(f"command: {' '.join([os.path.relpath(sys.executable, ROOT)] + sys.argv)}")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()}")
    if a.baseline is not None:
        return side_by_side(a)
    if a.only in (None, "realtime"):
        r = bench_realtime(a.seconds)
        print(f"real-time, DMM 50 Hz over {r['seconds']:.1f} s ({r['samples']} samples), received in another process: "
              f"jitter p50/p99/max {r['rx_jitter_p50_ms']:.2f}/{r['rx_jitter_p99_ms']:.2f}/{r['rx_jitter_max_ms']:.2f} ms, "
              f"missed periods {r['rx_missed_periods']}, max gap {r['rx_max_gap_periods']:.2f} periods")
        print(f"  plant publish side: p50/p99/max {r['plant_pub_jitter_p50_ms']:.2f}/{r['plant_pub_jitter_p99_ms']:.2f}/"
              f"{r['plant_pub_jitter_max_ms']:.2f} ms, missed {r['plant_missed_periods']}, late commands "
              f"{r['plant_late_commands']}, watchdog trips {r['plant_watchdog_trips']}; load {r['loadavg_before']} -> "
              f"{r['loadavg_after']}")
        print("  json:", json.dumps(r))
    if a.only in (None, "lockstep"):
        r = bench_lockstep(a.sim_seconds)
        print(f"lock-step, 100 Hz control: {r['sim_seconds']} sim s in {r['plant_wall_s']:.2f} wall s = "
              f"{r['sim_s_per_wall_s']:.1f}x real time ({r['steps_per_wall_s']:.0f} round trips/s, reply RTT "
              f"p50/p99 {r['reply_rtt_p50_ms']:.2f}/{r['reply_rtt_p99_ms']:.2f} ms); load {r['loadavg_before']}")
        print("  json:", json.dumps(r))
    if a.only in (None, "rates"):
        print("control rate (stiff, spin-up, 150 s, SSS over the last 60 s):")
        print("| control | KP dt / Ir | SSS 245 kN | SSS 191 kN |")
        print("|---|---|---|---|")
        rows = bench_rates()
        for i in range(0, len(rows), 2):
            a245, a191 = rows[i], rows[i + 1]
            f = lambda s: "blows up" if math.isnan(s) else f"{s:.3f}"  # noqa: E731
            print(f"| {a245['control']} | {a245['kp_dt_over_ir']:.2f} | {f(a245['severity'])} | {f(a191['severity'])} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
