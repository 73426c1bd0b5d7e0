"""``drill-twin calibrate``: fit the twin to two downhole logs the way the paper does (Sec. 3).

    drill-twin calibrate --stick-slip BAG --steady BAG --out FILE.yaml [--report DIR] [--validate]

The stick-slip log gives a0..a3 (binning + bounded least squares, Eq. 19), the steady
log nu1, nu2, a0m (OU MLE, Eq. 23-32). The output is a ROS 2 params file
(``/**: ros__parameters:``) that ``plant_node --ros-args --params-file`` and every CLI's
``--config`` load; metadata (the data's rpm and WOB, residuals, iterations) sits under
``calibration.*`` so it never overrides a user's operating point. The file is written
atomically (temporary file + rename) and only once everything else succeeded.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .. import topics
from ..config import config_dir, load_params, twin_config
from ..core.calibration import MIN_SAMPLES, CalibrationResult, LogData, calibrate, prepare_log, validation_runs
from ..errors import BagError, CalibrationError, ConfigError

__all__ = ["register", "run", "read_log", "write_params_file", "UNITS"]

#: unit name -> factor to SI, per quantity
UNITS: dict[str, dict[str, float]] = {
    "bit speed": {"rad/s": 1.0, "rpm": math.pi / 30.0},
    "TOB": {"N.m": 1.0, "kN.m": 1e3},
    "WOB": {"N": 1.0, "kN": 1e3},
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate", help="calibrate a0..a3, nu1, nu2, a0m from a stick-slip log and a steady log",
        description="Calibrate the twin from two downhole logs (paper Sec. 3): a0..a3 from the stick-slip log, "
                    "nu1, nu2, a0m from the steady (no stick-slip) log. Reads rosbag2 (MCAP, sqlite3), .mcap and "
                    "ROS 1 .bag files.")
    p.add_argument("--stick-slip", required=True, metavar="BAG", help="log with fully developed stick-slip")
    p.add_argument("--steady", required=True, metavar="BAG", help="log without stick-slip (bit at ~ nominal speed)")
    p.add_argument("--out", required=True, metavar="FILE.yaml", help="params file to write (ROS 2 params format)")
    p.add_argument("--report", metavar="DIR", help="write the paper's calibration figures and a summary here")
    p.add_argument("--validate", action="store_true",
                   help="simulate the calibrated twin at both logs' operating points and compare bit-speed statistics")
    p.add_argument("--bit-speed-topic", default=topics.BIT_SPEED, metavar="T", help=f"default {topics.BIT_SPEED}")
    p.add_argument("--tob-topic", default=topics.TOB, metavar="T", help=f"default {topics.TOB}")
    wob = p.add_mutually_exclusive_group()
    wob.add_argument("--wob-topic", default=None, metavar="T", help=f"WOB topic (default {topics.WOB})")
    wob.add_argument("--wob-kn", type=float, nargs="+", default=None, metavar="X",
                     help="WOB [kN] when it was not logged: one value for both logs, or two (stick-slip, steady)")
    p.add_argument("--bit-speed-unit", choices=tuple(UNITS["bit speed"]), default="rad/s")
    p.add_argument("--tob-unit", choices=tuple(UNITS["TOB"]), default="N.m")
    p.add_argument("--wob-unit", choices=tuple(UNITS["WOB"]), default="N")
    p.add_argument("--rpm", type=float, default=None, metavar="NOMINAL",
                   help="nominal top-drive speed [rpm] (default: the steady log's mean bit speed)")
    p.add_argument("--nan", choices=("refuse", "skip"), default="refuse",
                   help="NaN/inf samples: refuse the log (default) or drop them")
    p.add_argument("--sample-rate-hz", type=float, default=None, metavar="HZ",
                   help="the sensor's fixed sample rate: pair bit speed and TOB by index at this rate instead of "
                        "trusting the bag's log (receive) times (default: the stamps, or the mean rate when they "
                        "jitter)")
    p.add_argument("--skip-s", type=float, default=0.0, metavar="S",
                   help="ignore the first S seconds of each log (start-up transients; default 0)")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="twin params file for the drill string (bit radius) and the validation runs "
                        "(default config/twin.yaml)")
    p.add_argument("--min-samples", type=int, default=MIN_SAMPLES, help=f"fewest samples per log (default {MIN_SAMPLES})")
    p.add_argument("--max-iterations", type=int, default=50, help="h iterations of the stochastic step (default 50)")
    p.add_argument("--max-nfev", type=int, default=2000, help="evaluations per start of the Eq. 19 fit (default 2000)")
    p.add_argument("--validate-duration", type=float, default=None, metavar="S",
                   help="simulated time of each validation run [s] (default: the log's duration, at most 600)")
    p.add_argument("--validate-runs", type=int, default=3, metavar="N",
                   help="stochastic realizations per validation point (default 3)")
    p.add_argument("--seed", type=int, default=0, help="first seed of the validation runs (default 0)")
    p.set_defaults(func=run)


def _t_seconds(t_ns: np.ndarray, t0: int) -> np.ndarray:
    return (np.asarray(t_ns, np.int64) - t0).astype(np.float64) * 1e-9


def read_log(path: str, name: str, args: argparse.Namespace, wob_kn: float | None) -> LogData:
    """Read one bag's bit speed, TOB (and WOB) topics, convert to SI and check them."""
    from ..io.bags import read_float_series

    if not Path(path).exists():
        raise BagError(f"{name} log not found: {path}")
    want = [args.bit_speed_topic, args.tob_topic]
    wob_topic = None if wob_kn is not None else (args.wob_topic or topics.WOB)
    try:
        series = read_float_series(path, want + ([wob_topic] if wob_topic else []))
    except BagError as err:
        if wob_topic and args.wob_topic is None:
            try:
                read_float_series(path, want)
            except BagError:
                raise err from None
            raise BagError(f"{err}; if WOB was not logged, give it with --wob-kn") from None
        raise
    bit, tob = series[args.bit_speed_topic], series[args.tob_topic]
    wob = series.get(wob_topic) if wob_topic else None
    t0 = min(int(s.t_ns[0]) for s in (bit, tob, wob) if s is not None and len(s))

    def cut(s: Any, unit: float) -> tuple[np.ndarray, np.ndarray]:
        return _t_seconds(s.t_ns, t0), s.values * unit

    kw: dict[str, Any] = {}
    if wob is not None:
        kw = dict(zip(("t_wob_s", "wob_series_n"), cut(wob, UNITS["WOB"][args.wob_unit])))
    else:
        kw = {"wob_n": float(wob_kn) * 1e3}  # type: ignore[arg-type]
    return prepare_log(f"{name} log {path}", *cut(bit, UNITS["bit speed"][args.bit_speed_unit]),
                       *cut(tob, UNITS["TOB"][args.tob_unit]), nan=args.nan, min_samples=args.min_samples,
                       rate_hz=args.sample_rate_hz, skip_s=args.skip_s, **kw)


def _yaml_value(v: object) -> object:
    if isinstance(v, (bool, int, str)):
        return v
    return float(v)  # numpy scalars -> plain floats


def write_params_file(path: str | os.PathLike[str], params: dict[str, object], header: str = "") -> Path:
    """Write flat ``params`` as a ROS 2 params file (``/**: ros__parameters:``; dotted keys
    nested) atomically: a temporary file in the same directory, then a rename."""
    import yaml

    nested: dict[str, Any] = {}
    for k, v in params.items():
        node = nested
        *parents, leaf = k.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = _yaml_value(v)
    text = yaml.safe_dump({"/**": {"ros__parameters": nested}}, sort_keys=False, default_flow_style=False)
    out = Path(path)
    if not out.parent.is_dir():
        raise ConfigError(f"cannot write {out}: directory {out.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(header)
            fh.write(text)
        os.replace(tmp, out)
    except OSError as err:
        raise ConfigError(f"cannot write {out}: {err.strerror}") from err
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


def _print_result(res: CalibrationResult) -> None:
    d, s = res.deterministic, res.stochastic
    b, sp = d.bitrock, s.params
    print(f"stick-slip log: {res.stick_slip.n} samples, {res.stick_slip.duration_s:.1f} s, WOB "
          f"{res.stick_slip.wob_n / 1e3:.1f} kN, severity {res.severity_stick_slip:.2f}")
    print(f"steady log:     {res.steady.n} samples, {res.steady.duration_s:.1f} s, WOB "
          f"{res.steady.wob_n / 1e3:.1f} kN, severity {res.severity_steady:.2f}; nominal {res.rpm:.2f} rpm")
    for log in (res.stick_slip, res.steady):
        if log.n_dropped:
            print(f"note: {log.name}: {log.n_dropped} samples dropped (NaN/inf or outside the other topics' span)")
    for n in res.notes:
        print(f"note: {n}")
    print(f"a0 = {b.a0:.4f}  a1 = {b.a1:.4f} s/rad  a2 = {b.a2:.4f} s/rad  a3 = {b.a3:.4f} s^2/rad^2  "
          f"(residual rms {d.residual_rms_nm:.1f} N m over {d.bins.w_rad_s.size} intervals)")
    print(f"nu1 = {sp.nu1:.4f} +- {s.nu1_std:.4f} s^2/rad^2  nu2 = {sp.nu2:.5f} +- {s.nu2_std:.5f} s/rad  "
          f"a0m = {sp.a0m:.4f}  ({s.iterations} iterations)")


def run(args: argparse.Namespace) -> int:
    if args.rpm is not None and not (math.isfinite(args.rpm) and args.rpm > 0):
        raise ConfigError(f"--rpm must be a positive speed [rpm], got {args.rpm}")
    wob_ss = wob_st = None
    if args.wob_kn is not None:
        if len(args.wob_kn) > 2:
            raise ConfigError(f"--wob-kn takes one value (both logs) or two (stick-slip, steady), got {len(args.wob_kn)}")
        if not all(math.isfinite(x) and x > 0 for x in args.wob_kn):
            raise ConfigError(f"--wob-kn must be positive [kN], got {' '.join(map(str, args.wob_kn))}")
        wob_ss, wob_st = args.wob_kn[0], args.wob_kn[-1]
    if args.sample_rate_hz is not None and not (math.isfinite(args.sample_rate_hz) and args.sample_rate_hz > 0):
        raise ConfigError(f"--sample-rate-hz must be positive [Hz], got {args.sample_rate_hz}")
    if not (math.isfinite(args.skip_s) and args.skip_s >= 0):
        raise ConfigError(f"--skip-s must be >= 0 seconds, got {args.skip_s}")
    if args.min_samples < 100:
        raise ConfigError(f"--min-samples must be >= 100, got {args.min_samples}")
    if args.max_iterations < 1 or args.max_nfev < 1:
        raise ConfigError("--max-iterations and --max-nfev must be >= 1")
    if args.validate_runs < 1:
        raise ConfigError(f"--validate-runs must be >= 1, got {args.validate_runs}")
    if args.validate_duration is not None and not args.validate_duration > 0:
        raise ConfigError(f"--validate-duration must be positive [s], got {args.validate_duration}")
    out = Path(args.out)
    if not out.parent.is_dir():
        raise ConfigError(f"cannot write {out}: directory {out.parent.resolve()} does not exist")
    if out.is_dir():
        raise ConfigError(f"--out {out} is a directory; give a file name such as calibrated.yaml")
    if args.report and Path(args.report).exists() and not Path(args.report).is_dir():
        raise ConfigError(f"--report {args.report} exists and is not a directory")
    base = load_params(args.config or config_dir() / "twin.yaml")
    r_bit = twin_config(base).string.bit_radius_m

    ss = read_log(args.stick_slip, "stick-slip", args, wob_ss)
    st = read_log(args.steady, "steady", args, wob_st)
    res = calibrate(ss, st, r_bit, omega_rad_s=None if args.rpm is None else args.rpm * math.pi / 30.0,
                    max_nfev=args.max_nfev, max_iterations=args.max_iterations)
    _print_result(res)

    runs = ()
    if args.validate or args.report:
        which = ("stick_slip", "steady") if args.validate else ("steady",)
        dur = args.validate_duration
        if dur is None:
            dur = min(600.0, max(getattr(res, k).duration_s for k in which))
        runs = validation_runs(res, base, which=which, duration_s=dur, seed=args.seed, realizations=args.validate_runs)
    if args.validate:
        from ..calibration_report import validation_table

        print("validation (calibrated stochastic twin, continuous controller):")
        print(validation_table(runs))
    if args.report:
        from ..calibration_report import write_report

        paths = write_report(res, args.report, steady_run=runs[-1], runs=runs if args.validate else ())
        print(f"report: {', '.join(str(p) for p in paths)}")
    header = (f"# drill_twin calibration (paper Sec. 3), written by drill-twin calibrate\n"
              f"# stick-slip log: {args.stick_slip}\n# steady log: {args.steady}\n"
              f"# a0..a3: Eq. 19 fit on the stick-slip log; nu1, nu2, a0m: OU MLE on the steady log.\n"
              f"# calibration.*: metadata of the fit (the data's rpm and WOB are not the twin's operating point).\n")
    write_params_file(out, res.to_params(), header)
    print(f"wrote {out}")
    sys.stdout.flush()
    return 0
