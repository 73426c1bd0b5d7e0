"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
from typing import Any

from ..config import TwinConfig, load_params, load_stochastic, twin_config, config_dir
from ..errors import ConfigError
from ..params import STRATEGIES

__all__ = ["add_case_args", "case_config", "parse_ros_style"]


def add_case_args(p: argparse.ArgumentParser, *, rpm: float | None = 120.0, wob: float | None = 245.0) -> None:
    """--controller, --rpm, --wob-kn, --config, --stochastic, --seed, --control-rate-hz."""
    p.add_argument("--controller", choices=STRATEGIES, default=None, help="top-drive controller (default: stiff, or the config's)")
    p.add_argument("--rpm", type=float, default=None, help=f"top-drive set speed [rpm] (default {rpm})")
    p.add_argument("--wob-kn", type=float, default=None, help=f"weight on bit [kN] (default {wob})")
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
        out[k.strip()] = yaml.safe_load(v)
    return out


def case_config(args: argparse.Namespace) -> TwinConfig:
    """TwinConfig from --config plus the case flags (flags win)."""
    params = load_params(args.config or config_dir() / "twin.yaml")
    if args.controller is not None:
        params["strategy"] = args.controller
    if args.rpm is not None:
        if args.rpm <= 0:
            raise ConfigError(f"--rpm must be positive, got {args.rpm}")
        params["set_speed_rpm"] = args.rpm
    if args.wob_kn is not None:
        if args.wob_kn < 0:
            raise ConfigError(f"--wob-kn must be >= 0 kN, got {args.wob_kn} (weight on bit pushes down)")
        params["wob_kn"] = args.wob_kn
    if args.seed is not None:
        params["seed"] = args.seed
    if args.torque_limit_knm is not None:
        if args.torque_limit_knm <= 0:
            raise ConfigError(f"--torque-limit-knm must be > 0, got {args.torque_limit_knm}")
        params["torque_limit_nm"] = args.torque_limit_knm * 1e3
    if args.control_rate_hz is not None:
        params["control_rate_hz"] = args.control_rate_hz
    cfg = twin_config(params, continuous=args.control_rate_hz is None)
    if args.stochastic is not None:
        from dataclasses import replace

        cfg = replace(cfg, stochastic=load_stochastic(args.stochastic))
    return cfg
