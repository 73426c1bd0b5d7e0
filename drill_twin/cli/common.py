"""Argument helpers shared by the subcommands: case flags, ranges from the one schema,
output paths checked before any work.

Every check raises :class:`~drill_twin.errors.ConfigError` naming the flag, the value and
the allowed range, so the CLI prints one ``error:`` line and exits 2.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import Any, Iterable

from ..config import TwinConfig, check_params, config_dir, load_params, load_stochastic, twin_config
from ..errors import ConfigError
from ..params import PARAMS_BY_NAME, STRATEGIES

__all__ = ["add_case_args", "case_config", "operating_point_params", "parse_ros_style", "check_number", "number_type", "check_param_flag",
           "check_out_file", "write_sim_csv", "PLOT_SUFFIXES", "MAX_DURATION_S"]

#: Figure formats matplotlib's Agg canvas writes.
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".svgz", ".eps", ".ps", ".jpg", ".jpeg", ".tif", ".tiff", ".webp")
#: Longest simulated time one offline run accepts [s] (its trajectory is held in memory).
MAX_DURATION_S = 1e5


def number_type(what: str, lo: float = 0.0, *, lo_open: bool = True, integer: bool = False) -> Any:
    """An argparse ``type``: a finite number above ``lo`` (``lo_open``) or at least ``lo``, as int
    when ``integer``; a bad value is argparse's one-line error, ``argument --flag: must be WHAT``."""
    def parse(text: str) -> float | int:
        try:
            v = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if integer else 'a number'}; "
                                             f"it must be {what}") from None
        if not (math.isfinite(v) and (v > lo if lo_open else v >= lo)):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
        return v

    parse.__name__ = "integer" if integer else "number"
    return parse


def check_number(flag: str, value: float | int, lo: float | None = None, hi: float | None = None, unit: str = "",
                 *, lo_open: bool = False) -> float | int:
    """``value`` finite and in [lo, hi] (``(lo, hi]`` with ``lo_open``), else a ConfigError naming ``flag``."""
    u = f" [{unit}]" if unit and unit != "-" else ""

    def fmt(v: float | int | None, inf: str) -> str:
        if v is None:
            return inf
        if isinstance(v, int) or (float(v).is_integer() and abs(v) < 1e15):
            return str(int(v))
        return f"{v:g}"

    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{flag} must be a finite number{u}, got {value:g}")
    ok = (lo is None or (value > lo if lo_open else value >= lo)) and (hi is None or value <= hi)
    if not ok:
        rng = f"{'(' if lo_open else '['}{fmt(lo, '-inf')}, {fmt(hi, 'inf')}]"
        raise ConfigError(f"{flag} = {fmt(value, '')} is outside {rng}{u}")
    return value


def check_param_flag(flag: str, name: str, value: float, scale: float = 1.0, *, positive: bool = False,
                     unit: str | None = None) -> float:
    """A flag that sets schema parameter ``name`` (value * ``scale``): the schema's range, in the flag's unit."""
    spec = PARAMS_BY_NAME[name]
    lo = None if spec.min is None else spec.min / scale
    hi = None if spec.max is None else spec.max / scale
    unit = (spec.unit if scale == 1.0 else "") if unit is None else unit
    if positive and lo is not None and lo <= 0:
        return float(check_number(flag, value, 0.0, hi, unit, lo_open=True))
    return float(check_number(flag, value, lo, hi, unit))


def check_out_file(path: str | os.PathLike[str], flag: str, suffixes: Iterable[str] | None = None,
                   *, overwrite: bool = True) -> Path:
    """An output file we can write, checked before any work: suffix, parent directory, permission.

    The check really opens the file (append mode, nothing written) or creates and removes
    it, so it holds for any user, root included.
    """
    p = Path(path)
    if suffixes is not None:
        allowed = tuple(suffixes)
        if p.suffix.lower() not in allowed:
            raise ConfigError(f"{flag} {p}: unsupported file type {p.suffix or '(none)'!r}; "
                              f"use one of {', '.join(allowed)}")
    if p.is_dir():
        raise ConfigError(f"{flag} {p} is a directory; give a file name")
    if not p.parent.is_dir():
        raise ConfigError(f"cannot write {flag} {p}: directory {p.parent} does not exist")
    if p.exists():
        if not overwrite:
            raise ConfigError(f"{flag} {p} exists already; not overwriting")
        try:
            with open(p, "ab"):
                pass
        except OSError as err:
            raise ConfigError(f"cannot write {flag} {p}: {err.strerror}") from err
        return p
    try:
        with open(p, "xb"):
            pass
        p.unlink()
    except OSError as err:
        raise ConfigError(f"cannot write {flag} {p}: {err.strerror}") from err
    return p


def add_case_args(p: argparse.ArgumentParser, *, rpm: float | None = None, wob: float | None = None) -> None:
    """--controller, --rpm, --wob-kn, --config, --stochastic, --seed, --control-rate-hz, --torque-limit-knm."""
    rpm = PARAMS_BY_NAME["set_speed_rpm"].default if rpm is None else rpm
    wob = PARAMS_BY_NAME["wob_kn"].default if wob is None else wob
    from ..core.plugin import controller_choice

    p.add_argument("--controller", type=controller_choice, default=None, metavar="|".join(STRATEGIES) + "|plugin:PATH.py:make_law",
                   help="top-drive controller (default: stiff, or the config's); a plug-in law runs sampled "
                        "(--control-rate-hz, default 100 Hz)")
    p.add_argument("--rpm", type=float, default=None, help=f"top-drive set speed [rpm] (default {rpm:g})")
    p.add_argument("--wob-kn", type=float, default=None, help=f"weight on bit [kN] (default {wob:g})")
    p.add_argument("--config", default=None, help="params YAML (ROS params file or plain), default config/twin.yaml")
    p.add_argument("--stochastic", default=None, metavar="table3|table4|FILE",
                   help="stochastic bit-rock: the paper's Table 3 or 4, or a YAML with nu1, nu2, a0m")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the config's, 0)")
    p.add_argument("--control-rate-hz", type=float, default=None,
                   help="sample the controller at this rate (zero-order hold); default: continuous, as in the paper")
    p.add_argument("--torque-limit-knm", type=float, default=None, help="drive torque limit [kN m] (default: none)")


def parse_ros_style(items: list[str] | None) -> dict[str, Any]:
    """``name:=value`` pairs (YAML-typed values)."""
    import yaml

    out: dict[str, Any] = {}
    for it in items or []:
        if ":=" not in it:
            raise ConfigError(f"parameter override '{it}' must look like name:=value")
        k, v = it.split(":=", 1)
        if not k.strip():
            raise ConfigError(f"parameter override '{it}' has no name (name:=value)")
        try:
            out[k.strip()] = yaml.safe_load(v)
        except yaml.YAMLError as err:
            raise ConfigError(f"parameter override '{it}': the value is not a YAML scalar ({type(err).__name__})") from err
    return out


def operating_point_params(args: argparse.Namespace) -> tuple[dict, Path]:
    """The params of --config (default config/twin.yaml), checked, with --rpm, --wob-kn and --seed
    applied (flags win, each in the schema's range); and the file's path."""
    path = Path(args.config or config_dir() / "twin.yaml")
    params = load_params(path)
    check_params(params, where=str(path))  # names the file in the message
    if args.rpm is not None:
        params["set_speed_rpm"] = check_param_flag("--rpm", "set_speed_rpm", args.rpm, positive=True)
    if args.wob_kn is not None:
        params["wob_kn"] = check_param_flag("--wob-kn", "wob_kn", args.wob_kn)
    if args.seed is not None:
        params["seed"] = int(check_param_flag("--seed", "seed", args.seed))
    return params, path


def case_config(args: argparse.Namespace) -> TwinConfig:
    """TwinConfig from --config plus the case flags (flags win); every flag in the schema's range."""
    from ..core.plugin import base_strategy, is_plugin

    params, path = operating_point_params(args)
    plugin = is_plugin(args.controller)
    if args.controller is not None:
        params["strategy"] = base_strategy(args.controller)  # a plug-in starts from stiff's gains
    if args.torque_limit_knm is not None:
        params["torque_limit_nm"] = check_param_flag("--torque-limit-knm", "torque_limit_nm", args.torque_limit_knm,
                                                     1e3, positive=True, unit="kN m") * 1e3
    if args.control_rate_hz is not None:
        params["control_rate_hz"] = check_param_flag("--control-rate-hz", "control_rate_hz", args.control_rate_hz)
    cfg = twin_config(params, continuous=args.control_rate_hz is None and not plugin)
    if cfg.set_speed_rpm <= 0:
        raise ConfigError(f"set_speed_rpm must be > 0 rpm for a run (severity divides by the set speed), "
                          f"got {cfg.set_speed_rpm:g} from {path}")
    if args.stochastic is not None:
        from dataclasses import replace

        cfg = replace(cfg, stochastic=load_stochastic(args.stochastic))
    return cfg


_TOKEN = r"[A-Za-z_][A-Za-z0-9_]*"


def check_ros_name(flag: str, name: str, kind: str = "topic") -> str:
    """A valid ROS 2 topic name (``kind='topic'``: absolute, relative or ``~/``) or namespace
    (``kind='namespace'``), else a ConfigError saying what is wrong. Returns the name."""
    import re

    n = str(name)
    rules = "letters, digits and '_' in '/'-separated parts, a part not starting with a digit"
    if kind == "namespace":
        if n in ("", "/"):
            return n
        ok = re.fullmatch(rf"/?{_TOKEN}(/{_TOKEN})*", n) is not None
    else:
        ok = re.fullmatch(rf"(/|~/)?{_TOKEN}(/{_TOKEN})*", n) is not None and "__" not in n
    if not ok:
        raise ConfigError(f"{flag} {n!r} is not a valid ROS {kind} name ({rules}; no spaces, no trailing '/')")
    return n


def check_remap(flag: str, item: str) -> tuple[str, str]:
    """``OLD:=NEW`` with two valid topic names."""
    if ":=" not in item:
        raise ConfigError(f"{flag} {item!r} must look like OLD:=NEW")
    old, new = item.split(":=", 1)
    return check_ros_name(flag, old.strip()), check_ros_name(flag, new.strip())


def write_sim_csv(path: str | os.PathLike[str], res: Any) -> None:
    """A :class:`~drill_twin.core.simulate.SimResult`'s records as CSV (SI units in the header)."""
    import numpy as np

    hdr = "t_s,bit_speed_rad_s,top_speed_rad_s,top_torque_nm,tob_nm,H"
    try:
        np.savetxt(path, np.column_stack([res.t, res.w_bit, res.w_top, res.torque_top, res.tob, res.H]),
                   delimiter=",", header=hdr, comments="", fmt="%.9g")
    except OSError as err:
        raise ConfigError(f"cannot write {path}: {err.strerror}") from err
