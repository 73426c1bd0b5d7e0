"""``drill-twin tune``: search a controller's gains (KP, KI) that shrink the severe part of a map.

Writes to ``--out DIR``: ``params.yaml`` (a params file with the tuned gains, usable with
``--config`` and ``--params-file``), ``maps.csv`` and ``before_after.png`` (the map at the
starting and at the tuned gains, side by side) and ``history.csv`` (every evaluation).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..core.plugin import controller_choice
from ..errors import ConfigError
from ..params import STRATEGIES

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    from .severity_map import START_MODES

    p = subparsers.add_parser(
        "tune", help="tune a controller's gains (KP, KI) over a severity map",
        description="Bounded log-space derivative-free search of KP and KI minimising the share of the map with "
                    "severity (p95 when stochastic) above 0.8, then the mean severity. Never returns gains worse "
                    "than the starting ones on the same grid and seeds.")
    p.add_argument("--controller", default="softspeed", type=controller_choice,
                   metavar="|".join(STRATEGIES) + "|plugin:PATH.py:make_law")
    p.add_argument("--rpm", default="60:180:5", help="top-speed grid A:B:N [rpm] (default 60:180:5)")
    p.add_argument("--wob-kn", default="150:300:4", help="WOB grid A:B:N [kN] (default 150:300:4)")
    p.add_argument("--stochastic", default=None, metavar="table3|table4|config|FILE")
    p.add_argument("--realizations", type=int, default=50, help="realizations per point (default 50)")
    p.add_argument("--percentile", type=float, default=95.0, help="percentile of the stochastic severity")
    p.add_argument("--duration", type=float, default=150.0, help="simulated time per run [s] (default 150)")
    p.add_argument("--window", type=float, default=60.0, help="severity window [s] (default 60)")
    p.add_argument("--config", default=None, help="twin params file (default config/twin.yaml)")
    p.add_argument("--seed", type=int, default=0, help="map seed (realization r at point g uses [seed, g, r])")
    p.add_argument("--control-rate-hz", type=float, default=None,
                   help="sampled control at this rate (default: continuous; plug-ins: 100 Hz)")
    p.add_argument("--command-delay-periods", type=int, default=None, metavar="N",
                   help="tune for a loop whose commands apply N control periods late (needs --control-rate-hz; "
                        "default: the config's, 0)")
    p.add_argument("--start", default="spinup", choices=START_MODES, help="deterministic start (default spinup)")
    p.add_argument("--kp", type=float, default=None, help="starting KP [N m s/rad] (default: the configured one)")
    p.add_argument("--ki", type=float, default=None, help="starting KI [N m/rad] (default: the configured one)")
    p.add_argument("--kp-bounds", default=None, metavar="LO:HI", help="KP search range (default start/10:start*10)")
    p.add_argument("--ki-bounds", default=None, metavar="LO:HI", help="KI search range (default start/10:start*10)")
    p.add_argument("--method", default="nelder-mead", choices=("nelder-mead", "powell", "de"),
                   help="optimiser: bounded Nelder-Mead (default), Powell, or differential evolution (seeded)")
    p.add_argument("--max-evals", type=int, default=40, help="maps to compute at most, the start included (default 40)")
    p.add_argument("--opt-seed", type=int, default=0, help="seed of the optimiser (differential evolution)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes per map (default: all cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler address, or 'local'")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--no-progress", action="store_true", help="no per-evaluation lines on stderr")
    p.set_defaults(func=run)


def _bounds(text: str | None, flag: str, start: float) -> tuple[float, float]:
    from ..maps.tune import default_bounds

    if text is None:
        return default_bounds(start)
    parts = str(text).split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(f"{flag} '{text}' must be LO:HI (two positive numbers)") from None
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ConfigError(f"{flag} '{text}': need 0 < LO < HI (finite)")
    return lo, hi


def run(args: argparse.Namespace) -> int:
    from .common import check_number
    from .severity_map import _cores, _spec

    check_number("--max-evals", args.max_evals, 1, 100_000)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a directory")
    spec = _spec(args)  # every map option checked as severity-map checks it (a bad plug-in included)
    base = spec.base_config()
    kp0 = base.controller.kp if args.kp is None else args.kp
    ki0 = base.controller.ki if args.ki is None else args.ki
    for flag, v in (("--kp", kp0), ("--ki", ki0)):
        if not (v > 0 and math.isfinite(v)):
            raise ConfigError(f"{flag} {v:g}: the starting gain must be > 0 to search in log space")
    bounds = (_bounds(args.kp_bounds, "--kp-bounds", kp0), _bounds(args.ki_bounds, "--ki-bounds", ki0))
    for flag, v, (lo, hi) in (("--kp", kp0, bounds[0]), ("--ki", ki0, bounds[1])):
        if not lo <= v <= hi:
            raise ConfigError(f"{flag} {v:g} is outside its bounds [{lo:g}, {hi:g}]")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"cannot create --out {out}: {err.strerror}") from err
    workers = args.workers or _cores()

    from ..maps.tune import tune, write_outputs

    def report(ev) -> None:  # noqa: ANN001
        if not args.no_progress:
            sys.stderr.write(f"tune: map {ev.index + 1}/{args.max_evals}: KP {ev.gains[0]:.5g}, KI {ev.gains[1]:.5g} "
                             f"-> severe share {ev.score.share_severe:.3f}, mean {ev.score.mean_severity:.4f} "
                             f"({ev.wall_s:.1f} s)\n")
            sys.stderr.flush()

    res = tune(spec, start=(kp0, ki0), bounds=bounds, method=args.method, max_evals=args.max_evals,
               seed=args.opt_seed, workers=workers, scheduler=args.scheduler, on_eval=report)
    files = write_outputs(res, out, args.controller)
    for note in res.notes:
        sys.stderr.write(f"note: {note}\n")
    s, b = res.start, res.best
    print(f"start KP {s.gains[0]:.5g} KI {s.gains[1]:.5g}: severe share {s.score.share_severe:.3f}, "
          f"mean {s.score.mean_severity:.4f}")
    print(f"tuned KP {b.gains[0]:.5g} KI {b.gains[1]:.5g}: severe share {b.score.share_severe:.3f}, "
          f"mean {b.score.mean_severity:.4f} ({len(res.history)} maps, {args.method})")
    if not res.improved:
        print("warning: no gains better than the starting ones were found; params.yaml keeps the start")
    print(f"wrote {', '.join(str(out / f) for f in files)}")
    return 0
