"""``drill-twin severity-map``: deterministic / stochastic severity maps; ``compare A B``.

Every option is checked (ranges, realizations, percentile, stochastic file, config,
output directory) before any simulation starts; a mistake is one ``error:`` line, exit 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..errors import ConfigError
from ..core.plugin import controller_choice
from ..params import STRATEGIES
from .common import PLOT_SUFFIXES, check_number, check_out_file, check_param_flag

__all__ = ["register", "run"]

START_MODES = ("spinup", "equilibrium")  # drill_twin.maps.spec.START_MODES (not imported: keeps --help light)
MAX_WORKERS = 1024


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "severity-map",
        help="stick-slip severity maps over (rpm, WOB); 'severity-map compare A B' overlays two runs",
        description="Severity maps over a (top speed, WOB) grid, deterministic and stochastic Monte Carlo "
                    "(the paper's Figs. 15-20). 'drill-twin severity-map compare A B [--out PNG]' overlays "
                    "two finished runs.",
    )
    p.add_argument("compare", nargs="*", metavar="compare A B",
                   help="overlay two finished runs (directories or severity.nc files)")
    p.add_argument("--controller", default="stiff", type=controller_choice, metavar="|".join(STRATEGIES) + "|plugin:PATH.py:make_law",
                   help="top-drive controller: a built-in one or a plug-in law (see drill_twin/core/plugin.py)")
    p.add_argument("--rpm", default="40:200:17", help="top-speed grid A:B:N [rpm] (default 40:200:17)")
    p.add_argument("--wob-kn", default="100:300:21", help="WOB grid A:B:N [kN] (default 100:300:21)")
    p.add_argument("--stochastic", default=None, metavar="table3|table4|config|FILE",
                   help="stochastic bit-rock parameters (omit for a deterministic map)")
    p.add_argument("--realizations", type=int, default=400, help="Monte Carlo realizations per point (default 400)")
    p.add_argument("--percentile", type=float, default=95.0, help="percentile of the stochastic severity (0, 100]")
    p.add_argument("--duration", type=float, default=150.0, help="simulated time per run [s] (default 150)")
    p.add_argument("--window", type=float, default=None,
                   help="severity window at the end of each run [s] (default: 60, or half the duration if shorter)")
    p.add_argument("--config", default=None, help="twin params file (default config/twin.yaml)")
    p.add_argument("--seed", type=int, default=0, help="random seed (realization r at point g uses [seed, g, r])")
    p.add_argument("--control-rate-hz", type=float, default=None,
                   help="sampled top-drive control at this rate (default: the paper's continuous controller)")
    p.add_argument("--command-delay-periods", type=int, default=None, metavar="N",
                   help="apply each sampled command N control periods late, as a real-time twin whose controller "
                        "answers within N + 1 periods does (needs --control-rate-hz; default: the config's, 0)")
    p.add_argument("--start", default="spinup", choices=START_MODES,
                   help="deterministic run's start: from rest (default) or on the steady rotation")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address (tcp://host:8786), or 'local' for a LocalCluster of --workers")
    p.add_argument("--out", default=None, help="output directory (map mode) or PNG path (compare mode)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out instead of starting over")
    p.add_argument("--no-progress", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def _cores() -> int:
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover
        return max(1, os.cpu_count() or 1)


def _spec(args: argparse.Namespace):
    from ..maps import MapSpec, parse_range, stochastic_from_arg
    from ..maps.executors import check_scheduler
    from ..maps.spec import MAX_DURATION_S, MAX_REALIZATIONS

    rpm = parse_range(args.rpm, "--rpm", "rpm", "set_speed_rpm", positive=True)
    wob = parse_range(args.wob_kn, "--wob-kn", "kN", "wob_kn")
    check_number("--realizations", args.realizations, 1, MAX_REALIZATIONS)
    check_number("--percentile", args.percentile, 0.0, 100.0, lo_open=True)
    check_number("--duration", args.duration, 0.0, MAX_DURATION_S, "s", lo_open=True)
    if args.window is None:
        from .simulate import default_window_s

        args.window = default_window_s(args.duration)
    check_number("--window", args.window, 0.0, None, "s", lo_open=True)
    if args.window > args.duration:
        raise ConfigError(f"--window {args.window:g} s is longer than --duration {args.duration:g} s")
    check_number("--seed", args.seed, 0, 2**63 - 1)
    if args.control_rate_hz is not None:
        check_param_flag("--control-rate-hz", "control_rate_hz", args.control_rate_hz)
    if args.command_delay_periods is not None:
        check_param_flag("--command-delay-periods", "command_delay_periods", args.command_delay_periods)
    if args.workers is not None:
        check_number("--workers", args.workers, 1, MAX_WORKERS)
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    if args.config is not None and not Path(args.config).is_file():
        raise ConfigError(f"config file not found: {args.config}")
    sp = stochastic_from_arg(args.stochastic, args.config) if args.stochastic else None
    spec = MapSpec(controller=args.controller, rpm=rpm, wob_kn=wob, stochastic=sp,
                   stochastic_label=str(args.stochastic or ""), realizations=args.realizations if sp else 1,
                   percentile=args.percentile, duration_s=args.duration, window_s=args.window, seed=args.seed,
                   config_path=str(Path(args.config).resolve()) if args.config else None,
                   control_rate_hz=args.control_rate_hz, start=args.start,
                   command_delay_periods=args.command_delay_periods)
    base = spec.base_config()  # config errors surface now, before any work
    from ..core.plugin import probe

    probe(spec.controller, spec.point_config(0, base))  # a bad plug-in is one error line now
    from ..core.plugin import start_warning

    if start_warning(spec.controller, spec.start):
        sys.stderr.write(f"warning: {start_warning(spec.controller, spec.start)}\n")
    from ..core.controllers import check_sampled_stability

    warn = check_sampled_stability(base.controller, base.string.ir_kg_m2)
    if warn:
        sys.stderr.write(f"warning: {warn}\n")
    return spec


def _compare(args: argparse.Namespace) -> int:
    if len(args.compare) != 3:
        raise ConfigError("usage: drill-twin severity-map compare A B [--out PNG]")
    out = check_out_file(args.out or "severity_compare.png", "--out", PLOT_SUFFIXES)
    from ..maps import read_map
    from ..maps.plot import plot_compare

    a, b = read_map(args.compare[1]), read_map(args.compare[2])
    try:
        plot_compare(a, b, out, label_a=f"A: {Path(args.compare[1]).name}", label_b=f"B: {Path(args.compare[2]).name}")
    except OSError as err:
        raise ConfigError(f"cannot write {out}: {err.strerror or err}") from err
    print(f"wrote {out}")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.compare:
        if args.compare[0] != "compare":
            raise ConfigError(f"unexpected argument '{args.compare[0]}' (did you mean 'severity-map compare A B'?)")
        return _compare(args)
    from ..maps import prepare_out_dir, run_map

    if not args.out:
        raise ConfigError("--out DIR is required")
    spec = _spec(args)
    finished = prepare_out_dir(args.out, spec, args.resume)
    workers = args.workers or (1 if args.scheduler is None and spec.n_points == 1 else _cores())
    todo = spec.n_points - len(finished)
    mode = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{workers} process(es)"
    kind = (f"stochastic {spec.stochastic_label}, {spec.realizations} realizations, P{spec.percentile:g}"
            if spec.stochastic else "deterministic")
    if not args.no_progress:
        sys.stderr.write(f"severity-map: {spec.shape[0]} x {spec.shape[1]} grid ({todo} to run, {len(finished)} "
                         f"already done), {spec.controller}, {kind}, {spec.duration_s:g} s runs, on {mode}\n")
    t0 = time.perf_counter()
    try:
        res = run_map(spec, args.out, workers=workers, scheduler=args.scheduler, resume=args.resume,
                      progress=not args.no_progress, finished=finished)
    except KeyboardInterrupt:
        from ..maps import POINTS_FILE

        kept = sum(1 for _ in open(Path(args.out) / POINTS_FILE)) if (Path(args.out) / POINTS_FILE).exists() else 0
        sys.stderr.write(f"interrupted: {kept} of {spec.n_points} grid points kept in {args.out}; "
                         f"continue with the same command plus --resume\n")
        return 130
    wall = time.perf_counter() - t0
    for rpm, wob, r, t in res.blowups:
        who = "deterministic run" if r < 0 else f"realization {r}"
        sys.stderr.write(f"warning: blow-up (state non-finite or a speed beyond 100x the set speed) at rpm={rpm:g}, wob_kn={wob:g}, {who}, t={t:g} s; "
                         "excluded from the statistics\n")
    print(f"wrote {Path(args.out) / 'severity.csv'}, severity.nc, severity.png ({wall:.1f} s)")
    return 0
