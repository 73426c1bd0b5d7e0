"""``drill-twin estimate``: the live twin run offline on a recorded log's surface data.

Reads ``top_drive/speed`` [rad/s] and ``top_drive/torque`` [N m, applied over the period that
ended] from a bag, runs :class:`~drill_twin.core.estimation.EnsembleEstimator` over them and
writes ``DIR/estimate.csv`` (``t_s,bit_speed_rad_s,bit_speed_std_rad_s,tob_nm,severity``) and
the same as a rosbag2 MCAP bag ``DIR/estimate_bag`` (topics ``estimate/*``), at the DMM rate.
When the bag holds ``dmm/bit_speed`` too, the estimate is scored against it.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from .. import topics
from ..config import load_stochastic, twin_config
from ..errors import BagError, ConfigError
from .common import check_number, operating_point_params

__all__ = ["register", "run", "ESTIMATE_TOPICS", "CSV_HEADER"]

ESTIMATE_TOPICS = topics.ESTIMATE_TOPICS
CSV_HEADER = "t_s,bit_speed_rad_s,bit_speed_std_rad_s,tob_nm,severity"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("estimate", help="estimate the bit speed from a log's surface data (ensemble Kalman filter)",
                       description="Run the live twin (an ensemble Kalman filter of stochastic twins) on a bag's "
                                   "top-drive speed and torque; write DIR/estimate.csv and DIR/estimate_bag.")
    p.add_argument("--from", dest="bag", required=True, metavar="BAG", help="bag with top_drive/speed and torque")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created; must not hold an estimate)")
    p.add_argument("--config", default=None, help="params YAML of the model (default config/twin.yaml)")
    p.add_argument("--stochastic", default=None, metavar="table3|table4|FILE",
                   help="the coupled process (the filter's process noise); default: the config's, else table3")
    p.add_argument("--start-s", type=float, default=0.0, metavar="S", help="join the log this far in [s] (default 0)")
    p.add_argument("--members", type=int, default=128, help="ensemble members (default 128, EstimatorConfig's)")
    p.add_argument("--seed", type=int, default=None, help="members' noise and prior seed (default: the config's)")
    p.add_argument("--rpm", type=float, default=None, help="set speed of the prior's model run [rpm] (default: config)")
    p.add_argument("--wob-kn", type=float, default=None, help="weight on bit [kN] (default: the config's)")
    p.add_argument("--top-speed-topic", default=topics.TOP_SPEED, metavar="T", help=f"default {topics.TOP_SPEED}")
    p.add_argument("--top-torque-topic", default=topics.TOP_TORQUE, metavar="T", help=f"default {topics.TOP_TORQUE}")
    p.add_argument("--open-loop", action="store_true",
                   help="no update: the members only driven by the measured torque (to compare with the filter)")
    p.set_defaults(func=run)


def _spread(t: np.ndarray) -> float:
    """Largest deviation of a stamp series' steps from their median [s] (inf when they do not advance)."""
    d = np.diff(t) * 1e-9
    if d.size == 0 or not np.median(d) > 0:
        return math.inf
    return float(np.max(np.abs(d - np.median(d))))


def _pair(speed, torque, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:  # noqa: ANN001
    """(t_ns, top speed, torque over the period ending there, period [s]) from the two series.

    Equal counts and stamps: sample by sample. The plant's contract (one torque and one speed per
    period, its last state's torque without a speed): by index, timed by the steadier stamp series
    (a loaded lock-step recorder bunches some topics' stamps). Otherwise, for each speed the latest
    torque stamped at or before it (within half a period).
    """
    if len(speed) < 3 or len(torque) < 3:
        short = speed if len(speed) < 3 else torque
        raise BagError(f"{short.topic} has {len(short)} messages; the estimator needs a log of many samples")
    by_index = len(speed) <= len(torque) <= len(speed) + 1
    steady = torque if by_index and _spread(torque.t_ns) < _spread(speed.t_ns) else speed
    if _spread(steady.t_ns) == math.inf:
        raise BagError(f"{steady.topic}: the timestamps do not advance (median step 0 s)")
    period = float(np.median(np.diff(steady.t_ns))) * 1e-9
    n_sub = max(1, int(round(period / dt_s)))
    if abs(n_sub * dt_s - period) > 0.05 * period:
        raise ConfigError(f"the log's sample period {period * 1e3:.4g} ms is not a whole multiple of the model's "
                          f"dt_s = {dt_s:g} s; set dt_s in --config to divide it")
    if by_index:
        n = len(speed)
        return steady.t_ns[:n], speed.values, torque.values[:n], n_sub * dt_s
    # otherwise the latest torque at or before each speed sample (within half a period)
    idx = np.searchsorted(torque.t_ns, speed.t_ns + int(0.5 * period * 1e9), side="right") - 1
    ok = idx >= 0
    if ok.sum() < 3:
        raise BagError(f"{torque.topic} and {speed.topic} do not overlap in time")
    return speed.t_ns[ok], speed.values[ok], torque.values[idx[ok]], n_sub * dt_s


def run(args: argparse.Namespace) -> int:
    check_number("--start-s", args.start_s, 0.0, None, "s")
    check_number("--members", args.members, 2, 4096)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a directory")
    if (out / "estimate.csv").exists() or (out / "estimate_bag").exists():
        raise ConfigError(f"--out {out} already holds an estimate; not overwriting (give a new directory)")
    if not out.parent.is_dir():
        raise ConfigError(f"cannot write --out {out}: directory {out.parent} does not exist")
    params, _ = operating_point_params(args)
    cfg = twin_config(params)
    if args.stochastic is not None:
        cfg = replace(cfg, stochastic=load_stochastic(args.stochastic))
    elif cfg.stochastic is None:
        cfg = replace(cfg, stochastic=load_stochastic("table3"))
    from ..core.estimation import EnsembleEstimator, EstimatorConfig, can_join  # (after the checks: a mistake is quick)
    from ..io.bags import read_float_series, write_float_bag

    series = read_float_series(args.bag, [args.top_speed_topic, args.top_torque_topic])
    t_ns, w_top, torque, period = _pair(series[args.top_speed_topic], series[args.top_torque_topic], cfg.dt_s)
    t_s = (t_ns - t_ns[0]) * 1e-9
    start = np.flatnonzero(t_s >= args.start_s - 1e-9)
    if start.size < 2:
        raise ConfigError(f"--start-s {args.start_s:g} s is beyond the log's end ({t_s[-1]:.3f} s)")
    running = [int(k) for k in start if can_join(float(w_top[k]), cfg.omega_set)]
    if not running or running[0] >= t_s.size - 1:
        raise ConfigError(f"the top speed never reaches half the model's set speed ({cfg.set_speed_rpm:g} rpm) after "
                          f"--start-s: the filter starts on a running rig (set --rpm to the rig's)")
    k0 = running[0]
    if k0 > int(start[0]):
        sys.stderr.write(f"warning: the rig's top drive is below half the set speed until {t_s[k0]:.2f} s; "
                         f"the filter starts there\n")
    ecfg = EstimatorConfig(members=int(args.members), seed=int(cfg.seed))
    est = EnsembleEstimator(cfg, ecfg, period)
    every = max(1, int(round(1.0 / (cfg.dmm_rate_hz * period))))
    rows = []
    tns = []
    for k in range(k0 + 1, t_s.size):
        if not (math.isfinite(torque[k]) and math.isfinite(w_top[k])):
            e = est.step(torque[k] if math.isfinite(torque[k]) else est.ctrl[3, 0], None)  # a bad sample: forecast only
        else:
            e = est.step(torque[k], None if args.open_loop else w_top[k])
        if (k - k0) % every == 0:
            rows.append((t_s[k], e.bit_speed_rad_s, e.bit_speed_std_rad_s, e.tob_nm, e.severity))
            tns.append(int(t_ns[k]))
    if not rows:
        raise ConfigError("the log after --start-s is shorter than one DMM period: nothing to write")
    a = np.array(rows)
    out.mkdir(parents=True, exist_ok=True)
    try:
        np.savetxt(out / "estimate.csv", a, delimiter=",", header=CSV_HEADER, comments="", fmt="%.9g")
    except OSError as err:
        raise ConfigError(f"cannot write {out / 'estimate.csv'}: {err.strerror}") from err
    t_arr = np.array(tns, dtype=np.int64)
    write_float_bag(out / "estimate_bag", {name: (t_arr, a[:, i + 1]) for i, name in enumerate(ESTIMATE_TOPICS)})
    rf = est.estimate()
    print(f"estimate: {a.shape[0]} samples from {a[0, 0]:.2f} s to {a[-1, 0]:.2f} s ({ecfg.members} members"
          f"{', open loop' if args.open_loop else ''}); severity {a[-1, 4]:.3f} over the last "
          f"{min(ecfg.severity_window_s, a[-1, 0] - a[0, 0]):.0f} s; rock strength x{rf.rock_factor:.3f} "
          f"(+- {rf.rock_factor_std:.3f}) of the model's")
    _score(args.bag, t_ns[0], tns, a)
    print(f"wrote {out / 'estimate.csv'} and {out / 'estimate_bag'}")
    if a[-1, 0] - a[0, 0] < ecfg.severity_window_s:
        sys.stderr.write(f"warning: the estimate spans {a[-1, 0] - a[0, 0]:.1f} s, less than the severity window "
                         f"({ecfg.severity_window_s:g} s): its severity covers a shorter time\n")
    return 0


def _score(bag: str, t0_ns: int, tns: list[int], a: np.ndarray) -> None:
    """When the bag holds the downhole truth (dmm/bit_speed), print how the estimate compares."""
    from ..io.bags import read_float_series

    try:
        dmm = read_float_series(bag, [topics.BIT_SPEED])[topics.BIT_SPEED]
    except BagError:
        return
    t = np.array(tns, dtype=np.int64)
    inside = (t >= dmm.t_ns[0]) & (t <= dmm.t_ns[-1])
    if inside.sum() < 2:
        return
    truth = np.interp((t[inside] - t0_ns) * 1e-9, (dmm.t_ns - t0_ns) * 1e-9, dmm.values)
    err = a[inside, 1] - truth
    cover = float(np.mean(np.abs(err) <= 2.0 * a[inside, 2]))
    print(f"against the bag's {topics.BIT_SPEED}: RMS error {math.sqrt(float(np.mean(err ** 2))):.3f} rad/s, "
          f"within 2 std {100 * cover:.1f} % of the time")
    d = np.diff(dmm.t_ns) * 1e-9
    if d.size and (d.min() <= 0 or d.max() > 5 * np.median(d)):
        sys.stderr.write(f"warning: the bag's {topics.BIT_SPEED} stamps are irregular (steps from {d.min():.3g} s to "
                         f"{d.max():.3g} s, median {np.median(d):.3g} s): the score by stamp above is not reliable "
                         f"(a lock-step recording on a loaded machine bunches its stamps; compare by sample index)\n")
