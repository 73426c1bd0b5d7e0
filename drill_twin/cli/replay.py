"""``drill-twin simulate --top-speed-from BAG``: the twin driven along a logged top-drive speed.

Node 0 follows the logged speed (:mod:`drill_twin.core.replay`: prescribed motion through the
one compiled step), for the log's duration, from the log's first state; ``--validate``
compares the log's bit speed with the replayed twin's (severity, stick-slip period, bit-speed
mean and std, time stuck; the tolerances of ``calibrate --validate``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np

from .. import topics
from ..errors import BagError, ConfigError
from ..io.units import UNITS
from .common import MAX_DURATION_S, PLOT_SUFFIXES, case_config, check_number, check_out_file, write_sim_csv

__all__ = ["add_replay_args", "run_replay"]


def add_replay_args(p: argparse.ArgumentParser) -> None:
    """The replay flags of ``simulate``."""
    g = p.add_argument_group("replay of a logged top drive (docs/calibration.md)")
    g.add_argument("--top-speed-from", metavar="BAG", default=None,
                   help="drive node 0 along this log's top speed (prescribed motion, no controller) for the log's "
                        "duration, from its first state")
    g.add_argument("--top-speed-topic", default=topics.TOP_SPEED, metavar="T", help=f"default {topics.TOP_SPEED}")
    g.add_argument("--top-speed-unit", choices=tuple(UNITS["bit speed"]), default="rad/s", help="default rad/s")
    g.add_argument("--bit-speed-topic", default=topics.BIT_SPEED, metavar="T",
                   help=f"the log's bit speed (start state, --validate; default {topics.BIT_SPEED})")
    g.add_argument("--bit-speed-unit", choices=tuple(UNITS["bit speed"]), default=None,
                   help="default: --top-speed-unit")
    g.add_argument("--tob-topic", default=topics.TOB, metavar="T",
                   help=f"the log's TOB (start state; default {topics.TOB})")
    g.add_argument("--tob-unit", choices=tuple(UNITS["TOB"]), default="N.m", help="default N.m")
    g.add_argument("--wob-topic", default=topics.WOB, metavar="T",
                   help=f"the log's WOB, followed when logged unless --wob-kn is given (default {topics.WOB})")
    g.add_argument("--wob-unit", choices=tuple(UNITS["WOB"]), default="N", help="default N")
    g.add_argument("--log-window", default=None, metavar="A:B", help="replay only A <= t < B s of the log")
    g.add_argument("--sign", choices=("auto", "+1", "-1"), default="auto",
                   help="multiply the log's speeds and torques by this (auto: -1 when the top speed is mostly "
                        "negative)")
    g.add_argument("--validate", action="store_true",
                   help="compare the log's bit speed with the replayed twin's (needs the logged bit speed)")


def _read(path: str, topic: str, required: bool) -> Any:
    from ..io.bags import read_float_series

    try:
        return read_float_series(path, [topic])[topic]
    except BagError:
        if required:
            raise
        return None


def run_replay(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dataclasses import replace

    from ..core.replay import replay_top_speed, validate_replay, validation_text

    bag = args.top_speed_from
    if not Path(bag).exists():
        raise ConfigError(f"--top-speed-from {bag}: no such bag or file")
    if args.start is not None:
        raise ConfigError("--start does not apply to a replay: it starts from the log's first state")
    if args.plot:
        check_out_file(args.plot, "--plot", PLOT_SUFFIXES)
    if args.csv:
        check_out_file(args.csv, "--csv")
    cfg = case_config(args)
    if args.controller is not None or args.control_rate_hz is not None:
        sys.stderr.write("warning: --controller and --control-rate-hz are ignored in a replay: the top drive follows "
                         "the logged speed\n")
    from ..calibration import parse_window

    win = parse_window(args.log_window, "--log-window")
    top = _read(bag, args.top_speed_topic, True)
    if len(top) < 2:
        raise ConfigError(f"{bag}: {args.top_speed_topic} holds {len(top)} sample(s); a replay needs at least 2")
    t0 = int(top.t_ns[0])
    ts = (np.asarray(top.t_ns, np.int64) - t0) * 1e-9
    w = np.asarray(top.values, float) * UNITS["bit speed"][args.top_speed_unit]
    ok = np.isfinite(w)
    if not ok.all():
        sys.stderr.write(f"warning: {int((~ok).sum())} NaN/inf top-speed samples dropped\n")
        ts, w = ts[ok], w[ok]
    keep = np.ones(ts.size, bool)
    if win is not None:
        keep = (ts >= win[0]) & (ts < win[1])
        if keep.sum() < 2:
            raise ConfigError(f"--log-window {args.log_window} holds {int(keep.sum())} top-speed sample(s) of a "
                              f"{ts[-1]:.4g} s log")
    ts, w = ts[keep], w[keep]
    sign = {"+1": 1.0, "-1": -1.0}.get(args.sign, -1.0 if np.mean(w) < 0 else 1.0)
    if args.sign == "auto" and sign < 0:
        sys.stderr.write(f"note: the top speed is mostly negative (mean {np.mean(w) * 30 / math.pi:.4g} rpm): taken "
                         "as a clockwise-negative log, speeds and torques flipped (--sign +1 keeps them)\n")
    w = w * sign
    if not np.mean(w) > 0:
        raise ConfigError(f"the logged top speed averages {np.mean(w) * 30 / math.pi:.4g} rpm after --sign "
                          f"{args.sign}: a replay needs the drive turning (check --sign and --top-speed-unit)")
    t_start = float(ts[0])

    def series(topic: str, factor: float, required: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
        s = _read(bag, topic, required)
        if s is None or len(s) < 2:
            return None
        t = (np.asarray(s.t_ns, np.int64) - t0) * 1e-9 - t_start
        v = np.asarray(s.values, float) * factor
        m = np.isfinite(v)
        return t[m], v[m]

    bit_unit = args.bit_speed_unit or args.top_speed_unit
    bit = series(args.bit_speed_topic, UNITS["bit speed"][bit_unit] * sign, required=args.validate)
    tob = series(args.tob_topic, UNITS["TOB"][args.tob_unit] * sign)
    wob = None if args.wob_kn is not None else series(args.wob_topic, UNITS["WOB"][args.wob_unit])
    t_rel = ts - t_start
    span = float(t_rel[-1])
    dur = span if args.duration is None else float(check_number("--duration", args.duration, 0.0, span, "s",
                                                                lo_open=True))
    check_number("--duration", dur, 0.0, MAX_DURATION_S, "s", lo_open=True)
    window = min(60.0, dur / 2) if args.window is None else float(check_number("--window", args.window, 0.0, dur, "s",
                                                                               lo_open=True))
    w_bit0 = float(np.interp(0.0, *bit)) if bit is not None else None
    tob0 = float(np.interp(0.0, *tob)) if tob is not None else None
    val = None
    if args.validate:
        assert bit is not None
        val = validate_replay(cfg, t_rel, w, *bit, tob0_nm=tob0, wob_n=wob, duration_s=dur, window_s=window,
                              seed=cfg.seed)
        res = replace(val.result, window_s=window)
    else:
        res = replay_top_speed(cfg, t_rel, w, w_bit0_rad_s=w_bit0, tob0_nm=tob0, wob_n=wob, duration_s=dur,
                               window_s=window, seed=cfg.seed)
    omega = res.omega_set
    out: dict[str, Any] = {
        "replay": str(bag), "top_speed_topic": args.top_speed_topic, "duration_s": float(res.t[-1]),
        "window_s": window, "nominal_rpm": omega * 30 / math.pi,
        "wob": "logged" if wob is not None else f"{cfg.wob_kn:g} kN",
        "stochastic": cfg.stochastic is not None, "seed": cfg.seed, **res.summary(),
    }
    rows = list(val.rows) if val is not None else []
    if val is not None:
        out["validation"] = {"rows": {r[0]: {"log": r[2], "twin": r[3], "tolerance": r[4], "ok": r[5]} for r in rows},
                             "verdict": val.verdict}
    if args.csv:
        write_sim_csv(args.csv, res)
    if args.plot:
        from ..plotting import plot_runs

        plot_runs([(f"replay of {bag}: SSS {res.severity:.2f}", res)], args.plot)
    if args.json:
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
    else:
        from ..core.severity import SEVERE

        print(f"replay of {bag} ({args.top_speed_topic}, {res.t[-1]:.4g} s, mean {omega * 30 / math.pi:.4g} rpm, WOB "
              f"{out['wob']}): severity {res.severity:.3f} over the last {window:.4g} s "
              f"({'stick-slip' if res.severity > SEVERE else 'no severe stick-slip'})")
        if val is not None:
            print(validation_text(val, f"log {args.bit_speed_topic}"))
    if rows and any(r[5] is False for r in rows):
        sys.stderr.write("warning: the replayed twin differs from the log in: "
                         f"{', '.join(r[1] for r in rows if r[5] is False)} (string, law or damping?)\n")
    return 0
