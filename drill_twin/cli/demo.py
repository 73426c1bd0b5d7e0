"""``drill-twin demo``: the main job of ``make demo``.

Runs the offline twin at the paper's two field points (120 rpm; 245 kN and 191 kN) for the
stiff and SoftSpeed controllers, prints each severity and writes a plot of bit speed, top
speed and torque on bit against time.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..config import load_twin_config
from ..core.simulate import simulate
from ..plotting import plot_runs

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the field-point demo (what `make demo` runs)")
    p.add_argument("--out", default="out", help="output directory (default ./out)")
    p.add_argument("--duration", type=float, default=150.0, help="simulated time per run [s]")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    print(f"offline twin, continuous control as in the paper, severity over the last {min(60.0, args.duration / 2):g} s:")
    for strategy in ("stiff", "softspeed"):
        for wob in (245.0, 191.0):
            cfg = load_twin_config(continuous=True, overrides={"strategy": strategy, "wob_kn": wob})
            r = simulate(cfg, args.duration, window_s=min(60.0, args.duration / 2))
            verdict = "STICK-SLIP" if r.severity > 0.8 else "no severe stick-slip"
            print(f"  {strategy:9s} 120 rpm {wob:5.0f} kN  severity {r.severity:5.3f}  {verdict}")
            runs.append((f"{strategy}, 120 rpm, {wob:g} kN: SSS {r.severity:.2f}", r))
    png = plot_runs(runs, out / "field_points.png", title="drill_twin: the paper's field points")
    print(f"plot: {png}")
    return 0
