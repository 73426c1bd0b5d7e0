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
from ..core.bitrock import LAWS
from ..calibration import (MAX_RMS, MIN_SAMPLES, CalibrationResult, LogData, calibrate, parse_window, prepare_log,
                                validation_runs)
from ..errors import BagError, CalibrationError, ConfigError
from ..io.units import UNITS  # unit name -> exact factor to SI, per quantity (the table of docs/calibration.md)
from .common import check_out_file, number_type

__all__ = ["register", "run", "read_log", "resolve_rig", "write_params_file", "read_calibration", "UNITS", "RIG_KEYS",
           "META_NODE"]



def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate", help="calibrate the bit-rock law and the stochastic process from rig or field logs",
        description="Calibrate the twin of your rig from its logs (paper Sec. 3, extended): the bit-rock law (Eq. 5, "
                    "Stribeck or linear; --law auto picks by BIC) from a stick-slip log or window, nu1, nu2 (and a0m) "
                    "from a steady (no stick-slip) log or window. Reads rosbag2 (MCAP, sqlite3), .mcap and ROS 1 "
                    ".bag files ('drill-twin bag import' makes one from a CSV).")
    p.add_argument("--stick-slip", required=True, metavar="BAG", help="log with fully developed stick-slip")
    p.add_argument("--steady", default=None, metavar="BAG",
                   help="log without stick-slip (bit at ~ nominal speed); default: the stick-slip log when "
                        "--steady-window is given, else none (deterministic calibration only)")
    p.add_argument("--stick-slip-window", default=None, metavar="A:B",
                   help="use only A <= t < B seconds from the stick-slip log's start")
    p.add_argument("--steady-window", default=None, metavar="A:B",
                   help="use only A <= t < B seconds from the steady log's start (the same log may serve both)")
    p.add_argument("--out", required=True, metavar="FILE.yaml", help="params file to write (ROS 2 params format)")
    p.add_argument("--report", metavar="DIR", help="write the calibration figures, bitrock_fit.csv and a summary here")
    p.add_argument("--validate", action="store_true",
                   help="simulate the calibrated twin of your rig at the logs' operating points and compare")
    p.add_argument("--law", choices=(*LAWS, "auto"), default="eq5",
                   help="bit-rock law to fit: eq5 (the paper's, default), stribeck, linear, or auto (all, best BIC)")
    p.add_argument("--max-rms", type=number_type("a positive percentage"), default=100 * MAX_RMS, metavar="PCT",
                   help=f"largest relative RMS residual of an accepted fit [%%] (default {100 * MAX_RMS:g})")
    p.add_argument("--accept", action="store_true",
                   help="write a fit that ends on a search bound or misses --max-rms anyway (with warnings)")
    p.add_argument("--decimate-hz", type=number_type("a positive rate [Hz]"), default=None, metavar="F",
                   help="fit nu1, nu2 on the steady log subsampled to about F Hz")
    p.add_argument("--sign", choices=("auto", "+1", "-1"), default="auto",
                   help="multiply bit speed and TOB by this (auto: -1 for a log whose speed is mostly negative)")
    p.add_argument("--tob-sign", choices=("+1", "-1"), default="+1",
                   help="multiply the TOB alone by this (a torque sensor that counts the other way)")
    p.add_argument("--bit-radius-m", type=number_type("a positive radius [m]"), default=None, metavar="R",
                   help="bit radius [m] (default: the string file's bit_radius_m)")
    p.add_argument("--string", default=None, metavar="FILE",
                   help="your string or rig: a string YAML (sections, bit, bit_radius_m; see config/drill_string.yaml) "
                        "or a rig params file naming one (string_config_file, ir_kg_m2, gains, dt_s; see "
                        "config/rig_lab.yaml); default: --config's, else the packaged 5.2 km field string")
    p.add_argument("--bit-speed-topic", default=topics.BIT_SPEED, metavar="T", help=f"default {topics.BIT_SPEED}")
    p.add_argument("--tob-topic", default=topics.TOB, metavar="T", help=f"default {topics.TOB}")
    wob = p.add_mutually_exclusive_group()
    wob.add_argument("--wob-topic", default=None, metavar="T", help=f"WOB topic (default {topics.WOB})")
    wob.add_argument("--wob-kn", type=number_type("a positive WOB [kN]"), nargs="+", default=None, metavar="X",
                     help="WOB [kN] when it was not logged: one value for both logs, or two (stick-slip, steady)")
    for flag, q, si in (("--bit-speed-unit", "bit speed", "rad/s"), ("--tob-unit", "TOB", "N.m"),
                        ("--wob-unit", "WOB", "N")):
        p.add_argument(flag, choices=tuple(UNITS[q]), default=None,
                       help=f"unit of the {q} topic (default: the unit the bag records for it, else {si}; a flag "
                            "that contradicts a recorded unit is an error)")
    p.add_argument("--rpm", type=number_type("a positive speed [rpm]"), default=None, metavar="NOMINAL",
                   help="nominal top-drive speed [rpm] (default: the steady log's mean bit speed)")
    p.add_argument("--nan", choices=("refuse", "skip"), default="refuse",
                   help="NaN/inf samples: refuse the log (default) or drop them")
    p.add_argument("--sample-rate-hz", type=number_type("a positive rate [Hz]"), default=None, metavar="HZ",
                   help="the sensor's fixed sample rate: pair bit speed and TOB by index at this rate instead of "
                        "trusting the bag's log (receive) times (default: the stamps, or the mean rate when they "
                        "jitter)")
    p.add_argument("--skip-s", type=number_type(">= 0 seconds", lo_open=False), default=0.0, metavar="S",
                   help="ignore the first S seconds of each log (start-up transients; default 0)")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="twin params file for the validation runs (string, inertia, gains; default config/twin.yaml)")
    p.add_argument("--min-samples", type=number_type(">= 100", 100, lo_open=False, integer=True), default=MIN_SAMPLES, help=f"fewest samples per log (default {MIN_SAMPLES})")
    p.add_argument("--max-iterations", type=number_type(">= 1", 1, lo_open=False, integer=True), default=50, help="h iterations of the stochastic step (default 50)")
    p.add_argument("--max-nfev", type=number_type(">= 1", 1, lo_open=False, integer=True), default=2000,
                   help="effort of the global law search: generations = max(20, N/50) (default 2000)")
    p.add_argument("--validate-duration", type=number_type("a positive time [s]"), default=None, metavar="S",
                   help="simulated time of each validation run [s] (default: the log's duration, at most 600)")
    p.add_argument("--validate-runs", type=number_type(">= 1", 1, lo_open=False, integer=True), default=3, metavar="N",
                   help="stochastic realizations per validation point (default 3)")
    p.add_argument("--seed", type=int, default=0, help="seed of the law search and first seed of the validation runs")
    g = p.add_argument_group("string identification (the rig's string from its logs, docs/calibration.md)")
    g.add_argument("--identify-string", action="store_true",
                   help="identify the shaft's stiffness, the bit-end inertia and the damping (and the top inertia with "
                        "--top-torque-topic) from the stick-slip log's top and bit speeds and TOB; writes OUT.string.yaml")
    g.add_argument("--top-speed-topic", default=None, metavar="T", help="the top drive's speed topic (needed)")
    g.add_argument("--top-speed-unit", choices=("rad/s", "rpm"), default="rad/s", help="default rad/s")
    g.add_argument("--top-torque-topic", default=None, metavar="T", help="the top drive's torque topic (optional)")
    g.add_argument("--top-torque-unit", choices=("N.m", "kN.m", "ft.lbf", "kft.lbf"), default="N.m",
                   help="default N.m")
    g.add_argument("--identify-lowpass-hz", type=number_type("a positive frequency [Hz]"), default=None, metavar="F",
                   help="the zero-phase low-pass every column goes through (default: twice the bit speed's spectral "
                        "peak, at most a tenth of the log's rate)")
    p.set_defaults(func=run)


def _t_seconds(t_ns: np.ndarray, t0: int) -> np.ndarray:
    return (np.asarray(t_ns, np.int64) - t0).astype(np.float64) * 1e-9


def read_log(path: str, name: str, args: argparse.Namespace, wob_kn: float | None,
             window: tuple[float, float] | None = None, cache: dict[str, Any] | None = None,
             units_out: dict[str, str] | None = None) -> LogData:
    """Read one bag's bit speed, TOB (and WOB) topics, convert to SI and condition them
    (window, sign); ``cache`` keeps what was read per path (one log serving both steps).
    Units: the ``--*-unit`` flags, else those the bag records (:func:`drill_twin.io.units.resolve_unit`);
    ``units_out`` gets the units used, per quantity."""
    from ..io.bags import read_float_series

    if not Path(path).exists():
        raise BagError(f"{name} log not found: {path}")
    want = [args.bit_speed_topic, args.tob_topic]
    wob_topic = None if wob_kn is not None else (args.wob_topic or topics.WOB)
    key = f"{path}|{wob_topic}"
    if cache is not None and key in cache:
        series = cache[key]
    else:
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
        if cache is not None:
            cache[key] = series
    bit, tob = series[args.bit_speed_topic], series[args.tob_topic]
    wob = series.get(wob_topic) if wob_topic else None
    t0 = min(int(s.t_ns[0]) for s in (bit, tob, wob) if s is not None and len(s))

    def cut(s: Any, unit: float) -> tuple[np.ndarray, np.ndarray]:
        return _t_seconds(s.t_ns, t0), s.values * unit

    from ..io.units import resolve_unit, topic_units

    recorded = topic_units(path)
    used: dict[str, str] = {}
    for q, flag, ser in (("bit speed", "--bit-speed-unit", bit), ("TOB", "--tob-unit", tob),
                         ("WOB", "--wob-unit", wob)):
        if ser is not None:
            used[q], line = resolve_unit(q, getattr(args, flag[2:].replace("-", "_")), flag,
                                         recorded.get("/" + ser.topic.lstrip("/")), ser.topic)
            if line:
                print(line if line.startswith("warning:") else f"note: {name} log: {line}")
    if units_out is not None:
        units_out.update(used)
    kw: dict[str, Any] = {}
    if wob is not None:
        kw = dict(zip(("t_wob_s", "wob_series_n"), cut(wob, UNITS["WOB"][used["WOB"]])))
    else:
        kw = {"wob_n": float(wob_kn) * 1e3}  # type: ignore[arg-type]
    return prepare_log(f"{name} log {path}", *cut(bit, UNITS["bit speed"][used["bit speed"]]),
                       *cut(tob, UNITS["TOB"][used["TOB"]]), nan=args.nan, min_samples=args.min_samples,
                       rate_hz=args.sample_rate_hz, skip_s=args.skip_s, window_s=window, sign=args.sign,
                       tob_sign=float(args.tob_sign), **kw)


def _yaml_value(v: object) -> object:
    if isinstance(v, (bool, int, str)):
        return v
    return float(v)  # numpy scalars -> plain floats


#: The params-file section that holds the calibration's metadata. No node has this name, so
#: the twin (nodes and CLIs, whose loaders refuse unknown parameters) never reads it;
#: :func:`read_calibration` does.
META_NODE = "drill_twin_calibration"


def _nest(params: dict[str, object]) -> dict[str, Any]:
    nested: dict[str, Any] = {}
    for k, v in params.items():
        node = nested
        *parents, leaf = k.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = _yaml_value(v)
    return nested


def write_params_file(path: str | os.PathLike[str], params: dict[str, object], header: str = "") -> Path:
    """Write flat ``params`` as a ROS 2 params file (``/**: ros__parameters:``; dotted keys
    nested) atomically: a temporary file in the same directory, then a rename. Keys
    ``calibration.*`` go to the section :data:`META_NODE` (prefix dropped)."""
    import yaml

    real = {k: v for k, v in params.items() if not k.startswith("calibration.")}
    meta = {k[len("calibration."):]: v for k, v in params.items() if k.startswith("calibration.")}
    doc: dict[str, Any] = {"/**": {"ros__parameters": _nest(real)}}
    if meta:
        doc[META_NODE] = {"ros__parameters": _nest(meta)}
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=False)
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


def read_calibration(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A calibrated file's twin parameters plus its metadata as ``calibration.*`` keys."""
    out = load_params(path)
    meta = load_params(path, node_names=(META_NODE,))
    out.update({f"calibration.{k}": v for k, v in meta.items() if k not in out or meta[k] != out[k]})
    return out


#: Twin parameters that describe a rig (copied from --string's rig file or a non-default --config into the output).
RIG_KEYS = ("string_config_file", "n_pipe_elements", "ir_kg_m2", "dt_s", "control_rate_hz", "dmm_rate_hz", "strategy",
            "torque_limit_nm", "stiff.kp", "stiff.ki", "softspeed.kp", "softspeed.ki", "ztorque.kp", "ztorque.ki",
            "ztorque.mobility", "ztorque.hp_tau_s", "sign_eps_rad_s", "wob_kn", "set_speed_rpm")


def _unit(name: str) -> str:
    from ..params import PARAMS_BY_NAME

    spec = PARAMS_BY_NAME.get(name)
    u = spec.unit if spec else ""
    return "" if u in ("", "-") else f" {u}"


def resolve_rig(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any], str, float]:
    """(base params, rig params for the output, string file ('' = packaged), the string's bit radius [m]).

    ``--string FILE`` is a string YAML (has ``sections``) or a rig params file naming one
    in ``string_config_file`` (relative paths: from the working directory, else from the
    rig file's directory)."""
    import yaml

    base = load_params(args.config or config_dir() / "twin.yaml")
    out: dict[str, Any] = {}
    if args.config:
        from ..params import defaults

        d = defaults()
        out.update({k: base[k] for k in RIG_KEYS if k in base and base[k] != d.get(k)})
    string_file = str(base.get("string_config_file") or "")
    if args.string:
        sp = Path(args.string)
        if not sp.is_file():
            raise ConfigError(f"--string {args.string}: no such file (give your string YAML or rig params file)")
        try:
            data = yaml.safe_load(sp.read_text(encoding="utf-8"))
        except (yaml.YAMLError, UnicodeDecodeError) as err:
            raise ConfigError(f"--string {args.string} is not a YAML file: {str(err).splitlines()[0]}") from None
        if isinstance(data, dict) and "sections" in data:
            string_file = str(sp.resolve())
        else:
            rig = load_params(sp)
            unknown = [k for k in rig if k not in RIG_KEYS and not k.startswith("calibration.")]
            from ..params import PARAMS_BY_NAME

            bad = [k for k in unknown if k not in PARAMS_BY_NAME]
            if bad:
                raise ConfigError(f"--string {args.string}: unknown rig parameter(s) {', '.join(bad)} (a rig file holds "
                                  f"{', '.join(RIG_KEYS)})")
            sf = str(rig.get("string_config_file") or "")
            if not sf:
                raise ConfigError(f"--string {args.string}: neither a string YAML (no 'sections') nor a rig file "
                                  "naming one (string_config_file)")
            cand = Path(sf)
            if not cand.is_absolute() and not cand.is_file():
                # the working directory first (as the twin resolves it), then beside the rig file, then the
                # packaged config (config/rig_lab.yaml names config/rig_lab_string.yaml from the repository root)
                for c in (sp.parent / cand, config_dir().parent / cand, config_dir() / cand.name):
                    if c.is_file():
                        cand = c
                        break
            if not cand.is_file():
                raise ConfigError(f"--string {args.string}: its string_config_file {sf} does not exist")
            string_file = str(cand.resolve())
            rig = {k: v for k, v in rig.items() if k in RIG_KEYS}
            base.update(rig)
            out.update(rig)
    if string_file:
        base["string_config_file"] = string_file
        out["string_config_file"] = string_file
    try:
        r_string = twin_config(base).string.bit_radius_m
    except ConfigError as err:
        raise ConfigError(f"the twin's string/rig parameters are invalid: {err}") from None
    return base, out, string_file, r_string


def _print_result(res: CalibrationResult) -> None:
    from ..calibration import fmt_force, fmt_torque

    d, s = res.deterministic, res.stochastic
    ss = res.stick_slip
    print(f"stick-slip log: {ss.n} samples, {ss.duration_s:.1f} s at {ss.rate_hz:.4g} Hz, WOB {fmt_force(ss.wob_n)}, "
          f"severity {res.severity_stick_slip:.2f}")
    if res.steady is not None:
        st = res.steady
        print(f"steady log:     {st.n} samples, {st.duration_s:.1f} s at {st.rate_hz:.4g} Hz, WOB {fmt_force(st.wob_n)}, "
              f"severity {res.severity_steady:.2f}")
    print(f"nominal speed {res.rpm:.2f} rpm, bit radius {d.r_bit_m:g} m")
    for log in (res.stick_slip, res.steady):
        if log is not None and log.n_dropped:
            print(f"note: {log.name}: {log.n_dropped} samples dropped (NaN/inf or outside the other topics' span)")
    for n in res.notes:
        print(f"note: {n}")
    if len(d.candidates) > 1:
        print(f"bit-rock laws compared on {d.bins.w_rad_s.size} intervals (lower AIC/BIC is better):")
        for c in d.candidates:
            mark = "*" if c.law == d.law else " "
            flag = "" if c.honest else "  (not trusted: " + ("bound" if c.on_bound and any(
                "bound" in p for p in c.problems) else "residual") + ")"
            print(f"  {mark} {c.law:9s} residual {100 * c.rms_rel:6.2f} %  AIC {c.aic:9.2f}  BIC {c.bic:9.2f}{flag}")
    coeffs = "  ".join(f"{k} = {v:.4g}{_unit(k)}" for k, v in (d.chosen.coeffs if d.chosen else {}).items())
    print(f"law {d.law} ({d.selection}): {coeffs}")
    print(f"  residual rms {fmt_torque(d.residual_rms_nm)} = {100 * d.rms_rel:.2f} % of the mean TOB over "
          f"{d.bins.w_rad_s.size} intervals (max {fmt_torque(d.residual_max_nm)})")
    if s is not None:
        sp = s.params
        extra = f"  a0m = {sp.a0m:.4f}" if d.law == "eq5" else f"  level ratio {s.level:.4f}"
        print(f"nu1 = {sp.nu1:.4g} +- {s.nu1_std:.2g} s^2/rad^2  nu2 = {sp.nu2:.4g} +- {s.nu2_std:.2g} s/rad{extra}  "
              f"({s.iterations} iterations, {s.ou.n_pairs} pairs at {1 / s.ou.dt_s:.4g} Hz)")
        if s.ou_check is not None and s.ou_check.ou_like:
            c = s.ou_check
            print(f"  OU check: nu1 {' / '.join(f'{v:.4g}' for v in c.nu1)}, nu2 {' / '.join(f'{v:.4g}' for v in c.nu2)} "
                  f"at {' / '.join(f'{f}x' for f in c.factors)} decimation: consistent")
    for w in res.warnings:
        print(f"warning: {w}")


def _validation_text(runs: Any, string_file: str) -> str:
    from ..calibration.report import validation_table

    head = (f"validation: the calibrated twin of {string_file} (continuous controller)" if string_file else
            "validation: the calibrated twin of the PACKAGED field string (continuous controller)")
    return head + "\n" + validation_table(runs)


def run(args: argparse.Namespace) -> int:
    wob_ss = wob_st = None
    if args.wob_kn is not None:
        if len(args.wob_kn) > 2:
            raise ConfigError(f"--wob-kn takes one value (both logs) or two (stick-slip, steady), got {len(args.wob_kn)}")
        wob_ss, wob_st = args.wob_kn[0], args.wob_kn[-1]
    w_ss = parse_window(args.stick_slip_window, "--stick-slip-window")
    w_st = parse_window(args.steady_window, "--steady-window")
    out = check_out_file(args.out, "--out", (".yaml", ".yml"))
    if args.report and Path(args.report).exists() and not Path(args.report).is_dir():
        raise ConfigError(f"--report {args.report} exists and is not a directory")
    base, rig_out, string_file, r_string = resolve_rig(args)
    r_bit = args.bit_radius_m if args.bit_radius_m is not None else r_string
    derived: Path | None = None
    if args.identify_string and args.sample_rate_hz is not None:
        raise ConfigError("--identify-string pairs the top speed with the bit speed by their time stamps; drop "
                          "--sample-rate-hz (or re-stamp the log with 'drill-twin bag import')")
    if args.identify_string and not args.top_speed_topic:
        raise ConfigError("--identify-string needs the top drive's logged speed: give --top-speed-topic T (and "
                          "--top-speed-unit rpm|rad/s); the string is identified from the top and bit speeds and TOB")
    if args.bit_radius_m is not None and not math.isclose(args.bit_radius_m, r_string, rel_tol=1e-9) \
            and not args.identify_string:
        derived = out.with_name(out.stem + ".string.yaml")

    steady_path = args.steady if args.steady is not None else (args.stick_slip if w_st is not None else None)
    cache: dict[str, Any] = {}
    units: dict[str, str] = {}
    ss = read_log(args.stick_slip, "stick-slip", args, wob_ss, w_ss, cache, units)
    units_st: dict[str, str] = {}
    st = read_log(steady_path, "steady", args, wob_st, w_st, cache, units_st) if steady_path is not None else None
    res = calibrate(ss, st, r_bit, omega_rad_s=None if args.rpm is None else args.rpm * math.pi / 30.0,
                    max_nfev=args.max_nfev, max_iterations=args.max_iterations, law=args.law,
                    max_rms=args.max_rms / 100.0, accept=args.accept, decimate_hz=args.decimate_hz, seed=args.seed,
                    base=twin_config(base).bitrock)
    _print_result(res)
    ident, w_top_log = _identify(args, ss, res, r_bit) if args.identify_string else (None, None)

    params = dict(res.to_params())
    extra_notes: list[str] = []
    if string_file and not ("wob_kn" in rig_out and "set_speed_rpm" in rig_out):
        # a user's rig: the packaged operating point (245 kN, 120 rpm) would not suit it
        for k, v in (("set_speed_rpm", round(res.rpm, 6)), ("wob_kn", ss.wob_n / 1e3)):
            if k not in rig_out:
                params[k] = v
        extra_notes.append(f"operating point written as the stick-slip log's ({res.rpm:.4g} rpm, WOB "
                           f"{ss.wob_n:.4g} N) where your rig file sets no wob_kn / set_speed_rpm")
    twin_params = {**rig_out, **params}
    tmp_string: Path | None = None
    try:
        if derived is not None:
            import yaml

            src = Path(string_file) if string_file else config_dir() / "drill_string.yaml"
            data = yaml.safe_load(src.read_text(encoding="utf-8"))
            data["bit_radius_m"] = float(args.bit_radius_m)
            fd, name = tempfile.mkstemp(prefix=f".{derived.name}.", suffix=".tmp", dir=derived.parent)
            with os.fdopen(fd, "w") as fh:
                fh.write(f"# {src} with bit_radius_m = {args.bit_radius_m:g} m (--bit-radius-m), by drill-twin calibrate\n")
                yaml.safe_dump(data, fh, sort_keys=False)
            tmp_string = Path(name)
            extra_notes.append(f"--bit-radius-m {args.bit_radius_m:g} differs from the string's {r_string:g} m: the "
                               f"twin's string is {derived} (a copy with bit_radius_m = {args.bit_radius_m:g})")
            twin_params["string_config_file"] = str(derived.resolve())
        if ident is not None:  # the identified string replaces the rig's (and a --bit-radius-m copy)
            derived = out.with_name(out.stem + ".string.yaml")
            tmp_string = _write_identified(ident, r_bit, derived, base, twin_params, extra_notes, ss.wob_n, res.rpm,
                                           rig_given=bool(args.string or args.config))
        for n in extra_notes:
            print(f"note: {n}")
        run_params = {k: v for k, v in {**base, **twin_params}.items() if not k.startswith("calibration.")}
        if tmp_string is not None:
            run_params["string_config_file"] = str(tmp_string)
        runs: tuple = ()
        if args.validate or (args.report and st is not None):  # the report's PSD needs a twin run at the steady point
            which = ("stick_slip", "steady") if args.validate else ("steady",)
            dur = args.validate_duration
            if dur is None:
                dur = min(600.0, max(getattr(res, k).duration_s for k in which if getattr(res, k) is not None))
            if args.validate and not string_file:
                print("warning: --validate simulates the PACKAGED 5.2 km field string (config/drill_string.yaml, "
                      "R = 0.108 m), not your rig: give --string FILE (your string or rig YAML) to validate against it")
            runs = validation_runs(res, run_params, which=which, duration_s=dur, seed=args.seed,
                                   realizations=args.validate_runs)
        if args.validate:
            print(_validation_text(runs, str(derived) if ident is not None else string_file))
            for r in runs:
                if not r.verdict:
                    print(f"warning: the twin does not reproduce the {r.name.split(' log ')[0]} log within tolerance: "
                          f"{', '.join(r.failed)} (wrong rig parameters, law or string file?)")
        if args.validate and ident is not None:  # the identified twin driven by the logged top speed, beside the log
            from ..core.replay import validate_replay, validation_text

            rv = validate_replay(twin_config(run_params, continuous=True), ss.t_s, w_top_log, ss.t_s,
                                 ss.bit_speed_rad_s, tob0_nm=float(ss.tob_nm[0]), wob_n=ss.wob_n)
            print(validation_text(rv, f"stick-slip log {args.stick_slip}"))
            if not rv.verdict:
                print("warning: the identified twin, driven by the logged top speed, does not reproduce the stick-slip "
                      f"log within tolerance: {', '.join(rv.failed)} (the law, the damping, several modes?)")
        if args.report:
            from ..calibration.report import write_report

            paths = write_report(res, args.report, steady_run=runs[-1] if runs and st is not None else None,
                                 runs=runs if args.validate else ())
            print(f"report: {', '.join(str(p) for p in paths)}")
        meta = {"calibration.string_file": string_file or "(packaged config/drill_string.yaml)",
                "calibration.stick_slip_log": str(args.stick_slip),
                "calibration.steady_log": str(steady_path or ""),
                "calibration.units.bit_speed": units["bit speed"], "calibration.units.tob": units["TOB"],
                "calibration.units.wob": units.get("WOB", args.wob_unit or "N"), "calibration.sign": args.sign,
                "calibration.tob_sign": args.tob_sign}
        if units_st and units_st != units:  # the steady log was read in other units
            meta.update({f"calibration.units_steady.{k.replace('bit speed', 'bit_speed').lower()}": v
                         for k, v in units_st.items()})
        header = (f"# drill_twin calibration, written by drill-twin calibrate\n"
                  f"# stick-slip log: {args.stick_slip}"
                  + (f" [{args.stick_slip_window} s]" if args.stick_slip_window else "") + "\n"
                  f"# steady log: {steady_path or '(none: deterministic only)'}"
                  + (f" [{args.steady_window} s]" if args.steady_window else "") + "\n"
                  f"# law {res.law}: fit on the stick-slip log; nu1, nu2: OU MLE on the steady log.\n"
                  f"# string/rig: {twin_params.get('string_config_file') or 'the packaged field string'}; "
                  f"bit radius {r_bit:g} m.\n"
                  f"# calibration.*: metadata of the fit (the data's rpm and WOB are not the twin's operating point).\n")
        if tmp_string is not None and derived is not None:
            os.replace(tmp_string, derived)
            tmp_string = None
        if ident is not None:
            meta.update(ident.to_params())
        write_params_file(out, {**twin_params, **meta}, header)
    finally:
        if tmp_string is not None and tmp_string.exists():
            tmp_string.unlink()
    print(f"wrote {out}" + (f" and {derived}" if derived is not None else ""))
    sys.stdout.flush()
    return 0


# --------------------------------------------------------------------------- --identify-string
def _identify(args: argparse.Namespace, ss: LogData, res: CalibrationResult, r_bit: float) -> tuple[Any, np.ndarray]:
    """Read the stick-slip log's top speed (and torque) onto its samples and identify the string;
    returns the identification and the top speed [rad/s] on the log's samples."""
    from ..calibration.identify import identify_string
    from ..io.bags import read_float_series
    from ..io.units import UNITS as SI

    want = [args.bit_speed_topic, args.tob_topic, args.top_speed_topic]
    if args.top_torque_topic:
        want.append(args.top_torque_topic)
    s = read_float_series(args.stick_slip, want)
    firsts = [int(s[t].t_ns[0]) for t in (args.bit_speed_topic, args.tob_topic)]
    if args.wob_kn is None:  # read_log's time origin: the first of bit speed, TOB and WOB
        try:
            firsts.append(int(read_float_series(args.stick_slip, [args.wob_topic or topics.WOB])[
                args.wob_topic or topics.WOB].t_ns[0]))
        except BagError:
            pass
    t0 = min(firsts)

    def on_log(topic: str, factor: float) -> np.ndarray:
        ser = s[topic]
        t = _t_seconds(ser.t_ns, t0)
        v = ser.values * factor
        ok = np.isfinite(v)
        if ss.t_s[0] < t[ok][0] - 1e-9 or ss.t_s[-1] > t[ok][-1] + 1e-9:
            raise CalibrationError(f"{topic} does not cover the stick-slip window ({ss.t_s[0]:g}-{ss.t_s[-1]:g} s)")
        return np.interp(ss.t_s, t[ok], v[ok]) * ss.sign

    w_top = on_log(args.top_speed_topic, SI["bit speed"][args.top_speed_unit])
    t_top = on_log(args.top_torque_topic, SI["TOB"][args.top_torque_unit]) if args.top_torque_topic else None
    if float(np.mean(w_top)) <= 0:
        raise CalibrationError(f"the top speed {args.top_speed_topic} turns the other way than the bit (mean "
                               f"{float(np.mean(w_top)):.4g} rad/s after the log's sign): check its sign convention")
    ident = identify_string(ss.t_s, w_top, ss.bit_speed_rad_s, ss.tob_nm, bitrock=res.deterministic.bitrock,
                            wob_n=ss.wob_n, r_bit_m=r_bit, top_torque_nm=t_top, lowpass_hz=args.identify_lowpass_hz)
    e, o = ident.ee, ident.oe
    print(f"string identification on the stick-slip log ({e.n} samples, every column through a {e.lowpass_hz:.3g} Hz "
          "zero-phase low-pass):")
    print(f"  equation error: k = {e.k:.4g} +- {e.k_std:.2g} N m/rad  J = {e.J:.4g} +- {e.J_std:.2g} kg m^2  "
          f"c = {e.c:.4g} +- {e.c_std:.2g} N m s/rad  R^2 {e.r2:.4f} (bit acceleration)")
    if o is not None:
        print(f"  output error:   k = {o.k:.4g} +- {o.k_std:.2g} N m/rad  J = {o.J:.4g} +- {o.J_std:.2g} kg m^2  "
              f"c = {o.c:.4g} +- {o.c_std:.2g} N m s/rad  R^2 {o.r2:.4f} (bit speed; the twin replayed over "
              f"{o.segments} segments of {o.segment_s:.3g} s)")
    if ident.top is not None:
        tp = ident.top
        print(f"  top end:        Ir = {tp.ir:.4g} +- {tp.ir_std:.2g} kg m^2  R^2 {tp.r2:.4f} (top torque; the bit "
              f"channels fitted to lag the top's by {1e3 * tp.delay_s:.2g} ms)")
    print(f"  the twin gets ({ident.source}): k = {ident.k:.4g} N m/rad, J = {ident.J:.4g} kg m^2, c = {ident.c:.4g} "
          f"N m s/rad (bit end against a fixed top: {math.sqrt(ident.k / ident.J) / (2 * math.pi):.3g} Hz)")
    for w in ident.warnings:
        print(f"warning: {w}")
    return ident, w_top


def _write_identified(ident: Any, r_bit: float, path: Path, base: dict[str, Any], twin_params: dict[str, Any],
                      notes: list[str], wob_n: float, rpm: float, *, rig_given: bool) -> Path:
    """Write the identified string to a temporary file beside ``path`` (renamed with the output) and
    point ``twin_params`` at ``path``: one shaft element, the identified (or the rig's) top inertia, the
    log's operating point where the rig file sets none, a step that resolves the chain and the law's
    slope at rest (at the log's WOB ``wob_n`` [N]), and a warning when the drive's gains are the
    packaged field twin's (``rig_given`` False) and too stiff for this rig."""
    import yaml

    from ..core.bitrock import rest_stiffness
    from ..calibration.identify import string_yaml

    data = string_yaml(ident.k, ident.J, ident.c, r_bit)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(f"# identified by drill-twin calibrate --identify-string ({ident.source}): k = {ident.k:.6g} N m/rad, "
                 f"bit-end inertia J = {ident.J:.6g} kg m^2, damping c = {ident.c:.6g} N m s/rad\n"
                 "# an equivalent steel shaft (one element, 1 % of J) and a disk holding the rest of J; C = beta K\n")
        yaml.safe_dump(data, fh, sort_keys=False)
    twin_params["string_config_file"] = str(path.resolve())
    twin_params["n_pipe_elements"] = 1
    ir = ident.ir
    if ir is not None:
        twin_params["ir_kg_m2"] = float(ir)
    else:
        ir = float(base.get("ir_kg_m2", twin_params.get("ir_kg_m2", 900.0)) or 900.0)
        print(f"warning: the top inertia is not identified (no --top-torque-topic): the twin keeps ir_kg_m2 = {ir:g} "
              "kg m^2 of your rig or config; a replay of the logged top speed (simulate --top-speed-from) does not "
              "use it, a run with a controller does")
    for k, v in (("set_speed_rpm", round(rpm, 6)), ("wob_kn", wob_n / 1e3)):
        twin_params.setdefault(k, v)  # an identified rig is the user's: the packaged 120 rpm / 245 kN would not suit it
    try:
        cfg = twin_config({k: v for k, v in {**base, **twin_params, "string_config_file": name}.items()
                           if not k.startswith("calibration.")})
    except ConfigError as err:
        os.unlink(name)
        raise ConfigError(f"the identified string does not make a valid twin: {err}") from None
    fastest = max(math.sqrt(ident.k * (1.0 / ir + 1.0 / ident.J)),
                  rest_stiffness(cfg.bitrock, wob_n, r_bit) / ident.J)
    if cfg.dt_s * fastest > 0.5:
        period = 1.0 / float(twin_params.get("control_rate_hz", base.get("control_rate_hz", 100.0)) or 100.0)
        twin_params["dt_s"] = period / math.ceil(period * fastest / 0.5)
        notes.append(f"dt_s {cfg.dt_s:g} s does not resolve the identified rig (fastest rate {fastest:.4g} 1/s): "
                     f"written as {twin_params['dt_s']:g} s (a whole fraction of the control period)")
    kp = cfg.controller.kp
    if kp * float(twin_params.get("dt_s", cfg.dt_s)) / ir > 0.5:
        print(f"warning: the drive's speed loop ({cfg.controller.strategy} kp = {kp:g} N m s/rad"
              + (", the packaged field twin's" if not rig_given else "") + f") is far too stiff for a top inertia of "
              f"{ir:.4g} kg m^2 at dt_s = {float(twin_params.get('dt_s', cfg.dt_s)):g} s: runs with a controller "
              "(simulate, up, severity-map) would blow up; give --string RIG.yaml with your drive's gains "
              "(stiff.kp, stiff.ki, ...). A replay of the logged top speed (simulate --top-speed-from) needs none")
    notes.append(f"the twin's string is the identified one: {path} (k, J, c above; one element)")
    return Path(name)
