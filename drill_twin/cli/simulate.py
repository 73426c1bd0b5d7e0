"""``drill-twin simulate``: one offline run of the twin."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict

from ..errors import ConfigError
from .common import (MAX_DURATION_S, PLOT_SUFFIXES, add_case_args, case_config, check_number, check_out_file,
                     check_param_flag, write_sim_csv)

__all__ = ["register", "run", "default_window_s"]


def default_window_s(duration_s: float) -> float:
    """The severity window when none is given [s]: 60 s, or half the run when that is shorter
    (``simulate`` and ``severity-map`` alike)."""
    return min(60.0, duration_s / 2)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="simulate one case offline and print its severity",
                       description="Simulate one case offline (same model and step as the ROS plant).")
    add_case_args(p)
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time [s] (default 150; a replay: the log's duration)")
    p.add_argument("--window", type=float, default=None,
                   help="severity window at the end [s] (default: 60, or half the duration if shorter)")
    p.add_argument("--start", choices=("spinup", "equilibrium", "deterministic"), default=None,
                   help="initial condition (default: spinup; stochastic: the deterministic run's end state)")
    p.add_argument("--command-delay-periods", type=int, default=None, metavar="N",
                   help="apply each sampled command N control periods late: what a real-time twin does with a "
                        "controller that answers within N + 1 periods (needs --control-rate-hz; docs/ros.md)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="PNG", help="write bit/top speed and TOB against time")
    p.add_argument("--csv", metavar="CSV", help="write the sampled trajectories")
    from .replay import add_replay_args

    add_replay_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if getattr(args, "top_speed_from", None):
        from .replay import run_replay

        return run_replay(args)
    if getattr(args, "validate", False):
        raise ConfigError("--validate compares a replay with its log: give --top-speed-from BAG")
    if args.duration is None:
        args.duration = 150.0
    check_number("--duration", args.duration, 0.0, MAX_DURATION_S, "s", lo_open=True)
    if args.window is None:
        args.window = default_window_s(args.duration)
    check_number("--window", args.window, 0.0, None, "s", lo_open=True)
    if args.window > args.duration:
        raise ConfigError(f"--window {args.window:g} s is longer than --duration {args.duration:g} s")
    if args.plot:
        check_out_file(args.plot, "--plot", PLOT_SUFFIXES)
    if args.csv:
        check_out_file(args.csv, "--csv")
    cfg = case_config(args)
    if args.command_delay_periods is not None:
        d = int(check_param_flag("--command-delay-periods", "command_delay_periods", args.command_delay_periods))
        if not cfg.controller.sampled:
            raise ConfigError("--command-delay-periods needs a sampled controller: add --control-rate-hz "
                              "(e.g. 100, the ROS twin's rate)")
        from dataclasses import replace

        cfg = replace(cfg, controller=replace(cfg.controller, delay_periods=d))
    from ..core.controllers import check_sampled_stability

    if check_sampled_stability(cfg.controller, cfg.string.ir_kg_m2):
        sys.stderr.write(f"warning: {check_sampled_stability(cfg.controller, cfg.string.ir_kg_m2)}\n")
    if cfg.controller.sampled and args.duration < cfg.controller.control_period_s:
        raise ConfigError(f"--duration {args.duration:g} s is shorter than one control period "
                          f"({cfg.controller.control_period_s:g} s)")
    from ..core.plugin import is_plugin, probe
    from ..core.severity import SEVERE
    from ..core.simulate import simulate

    probe(args.controller, cfg)  # a bad plug-in is one error line before the run
    from ..core.plugin import start_warning

    if start_warning(args.controller, args.start):
        sys.stderr.write(f"warning: {start_warning(args.controller, args.start)}\n")
    res = simulate(cfg, args.duration, start=args.start, window_s=args.window, controller=args.controller)
    name = args.controller if is_plugin(args.controller) else cfg.controller.strategy
    out = {
        "controller": name,
        "rpm": cfg.set_speed_rpm,
        "wob_kn": cfg.wob_kn,
        "stochastic": None if cfg.stochastic is None else asdict(cfg.stochastic),
        "seed": cfg.seed,
        "duration_s": args.duration,
        "window_s": args.window,
        "control_period_s": cfg.controller.control_period_s,
        "command_delay_periods": cfg.controller.delay_periods,
        **res.summary(),
    }
    if args.csv:
        write_sim_csv(args.csv, res)
    if args.plot:
        from ..plotting import plot_runs

        plot_runs([(f"{name}, {cfg.set_speed_rpm:g} rpm, {cfg.wob_kn:g} kN: SSS {res.severity:.2f}", res)],
                  args.plot)
    if args.json:
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(f"{name} at {cfg.set_speed_rpm:g} rpm, {cfg.wob_kn:g} kN: severity {res.severity:.3f}"
              f" ({'stick-slip' if res.severity > SEVERE else 'no severe stick-slip'})")
    return 0
