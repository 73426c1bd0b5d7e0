"""``drill-twin demo``: the main job of ``make demo``.

1. The offline twin at the paper's two field points (120 rpm; 245 kN and 191 kN) for the
   stiff and SoftSpeed controllers: each severity, as the paper's claims go.
2. The closed loop over DDS: plant_node and controller_node (stiff) as separate processes
   in lock-step at 120 rpm / 245 kN, recorded by recorder_node into a rosbag2 MCAP bag
   under ``bags/``; prints the plant's severity and the bag's path.
3. A plot of bit speed, top speed and torque on bit against time, read back from the bag.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import load_twin_config
from ..core.simulate import simulate
from ..errors import DrillTwinError
from ..plotting import plot_runs
from .. import topics

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the field-point demo (what `make demo` runs)")
    p.add_argument("--out", default="out", help="directory for the plots (default ./out)")
    p.add_argument("--bags", default="bags", help="directory for the recorded bag (default ./bags)")
    p.add_argument("--duration", type=float, default=150.0, help="simulated time per run [s] (default 150)")
    p.add_argument("--controller", default="stiff", choices=("stiff", "softspeed", "ztorque"),
                   help="controller of the DDS closed loop (default stiff)")
    p.add_argument("--wob-kn", type=float, default=245.0, help="WOB of the DDS closed loop [kN] (default 245)")
    p.add_argument("--offline-only", action="store_true", help="skip the DDS closed loop")
    p.set_defaults(func=run)


@dataclass(frozen=True)
class _Trace:
    t: np.ndarray
    w_bit: np.ndarray
    w_top: np.ndarray
    tob: np.ndarray


def _trace_from_bag(bag: Path) -> _Trace:
    from ..io.bags import read_float_series

    s = read_float_series(bag, [topics.BIT_SPEED, topics.TOB, topics.TOP_SPEED])
    t0 = s[topics.BIT_SPEED].t_ns[0]
    t = (s[topics.BIT_SPEED].t_ns - t0) * 1e-9
    top = s[topics.TOP_SPEED]
    w_top = np.interp(t, (top.t_ns - t0) * 1e-9, top.values)
    return _Trace(t=t, w_bit=s[topics.BIT_SPEED].values, w_top=w_top, tob=s[topics.TOB].values)


def run(args: argparse.Namespace) -> int:
    if args.duration <= 0:
        raise DrillTwinError(f"--duration must be positive, got {args.duration}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    window = min(60.0, args.duration / 2)
    runs = []
    print(f"1) offline twin, continuous control as in the paper, severity over the last {window:g} s:")
    for strategy in ("stiff", "softspeed"):
        for wob in (245.0, 191.0):
            cfg = load_twin_config(continuous=True, overrides={"strategy": strategy, "wob_kn": wob})
            r = simulate(cfg, args.duration, window_s=window)
            verdict = "STICK-SLIP" if r.severity > 0.8 else "no severe stick-slip"
            print(f"   {strategy:9s} 120 rpm {wob:5.0f} kN  severity {r.severity:5.3f}  {verdict}", flush=True)
            runs.append((f"offline, {strategy}, 120 rpm, {wob:g} kN: SSS {r.severity:.2f}", r))
    png = plot_runs(runs, out / "field_points.png", title="drill_twin offline: the paper's field points")
    print(f"   plot: {png}")
    if args.offline_only:
        return 0

    from .up import closed_loop, format_report

    bags = Path(args.bags)
    bags.mkdir(parents=True, exist_ok=True)
    bag = bags / f"demo_{args.controller}_{args.wob_kn:g}kN_{time.strftime('%Y%m%d_%H%M%S')}"
    print(f"2) closed loop over DDS (plant_node + controller_node, lock-step, {args.controller}, 120 rpm, "
          f"{args.wob_kn:g} kN, {args.duration:g} s), recording {bag} ...", flush=True)
    res = closed_loop(args.controller, "lockstep", args.duration, overrides={"wob_kn": args.wob_kn,
                      "severity_window_s": window}, record_dir=str(bag))
    if res.report is not None:
        print("   " + format_report(res.report).replace("\n", "\n   "))
    if res.exit_code != 0:
        raise DrillTwinError(f"the closed loop failed (exit codes {res.returncodes}); see the nodes' logs above")
    print(f"   bag: {bag}  (drill-twin bag info {bag})")
    trace = _trace_from_bag(bag)
    png = plot_runs([(f"DDS lock-step, {args.controller}, 120 rpm, {args.wob_kn:g} kN "
                      f"(from the bag): SSS {res.report['severity']:.2f}", trace)],
                    out / "closed_loop.png", title="drill_twin over ROS 2: bit speed, top speed, torque on bit")
    print(f"3) plot from the bag: {png}")
    return 0
