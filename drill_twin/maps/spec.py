"""What defines a severity map: the grid, the run settings, the base twin config.

:class:`MapSpec` is hashable and JSON-able (its fingerprint guards ``--resume``); every
range is checked against the one parameter schema (:mod:`drill_twin.params`) as
``simulate`` checks its flags, and a grid too big to hold is refused before anything is
allocated.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np

from ..config import StochasticParams, TwinConfig, check_params, config_dir, load_params, load_stochastic, load_twin_config
from ..core.normals import STREAM_DESCRIPTION
from ..errors import ConfigError
from ..params import PARAMS_BY_NAME

__all__ = ["parse_range", "MapSpec", "stochastic_from_arg", "FIELD_POINTS", "START_MODES", "MAX_AXIS_POINTS",
           "MAX_POINTS", "MAX_SEVERITIES", "MAX_REALIZATIONS", "MAX_DURATION_S"]

FIELD_POINTS = ((120.0, 245.0), (120.0, 191.0))  # (rpm, WOB kN) of the paper's field logs
START_MODES = ("spinup", "equilibrium")
#: Limits that keep a map's arrays in memory: points per axis, grid points, stored severities.
MAX_AXIS_POINTS = 10_000
MAX_POINTS = 100_000
MAX_SEVERITIES = 50_000_000  # points x realizations (float64: 400 MB)
MAX_REALIZATIONS = 1_000_000
#: Longest simulated time of one run [s] (a trajectory is held in memory).
MAX_DURATION_S = 1e5


def parse_range(spec: str, name: str, unit: str, param: str | None = None, *, positive: bool = False
                ) -> tuple[float, ...]:
    """``A:B:N`` -> N points from A to B inclusive (``A`` alone = one point).

    ``param``: the schema parameter the values set; its range applies (``positive``: the
    lower bound is exclusive 0, e.g. the set speed, where severity divides by it).
    """
    s = str(spec).strip()
    parts = s.split(":")
    try:
        if len(parts) == 1:
            a = b = float(parts[0])
            n = 1
        elif len(parts) == 3:
            a, b = float(parts[0]), float(parts[1])
            nf = float(parts[2])
            if not math.isfinite(nf) or nf != int(nf):
                raise ValueError
            n = int(nf)
        else:
            raise ValueError
    except ValueError:
        raise ConfigError(f"{name} range '{s}' must be A:B:N (N points from A to B [{unit}]) or one number") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ConfigError(f"{name} range '{s}': bounds must be finite [{unit}]")
    if n < 1:
        raise ConfigError(f"{name} range '{s}' is empty: N must be >= 1")
    if n > MAX_AXIS_POINTS:
        raise ConfigError(f"{name} range '{s}': N = {n} points is more than {MAX_AXIS_POINTS} per axis")
    if b < a:
        raise ConfigError(f"{name} range '{s}' is reversed: B ({b:g}) < A ({a:g}) [{unit}]")
    if n > 1 and b == a:
        raise ConfigError(f"{name} range '{s}' is empty: A = B with N = {n} points")
    if n == 1 and b != a:
        raise ConfigError(f"{name} range '{s}': N = 1 needs A = B (or give one number)")
    lo, hi = 0.0, math.inf
    if param is not None:
        p = PARAMS_BY_NAME[param]
        lo, hi = float(p.min if p.min is not None else -math.inf), float(p.max if p.max is not None else math.inf)
    if positive and lo <= 0 and a <= 0:
        raise ConfigError(f"{name} range '{s}': values must be > 0 [{unit}] (severity divides by it)")
    if a < lo or b > hi:
        if param is None:
            raise ConfigError(f"{name} range '{s}': values must be >= 0 [{unit}]")
        raise ConfigError(f"{name} range '{s}': values must be in [{lo:g}, {hi:g}] [{unit}] "
                          f"(the range simulate accepts for {param})")
    return tuple(float(v) for v in np.linspace(a, b, n))


@dataclass(frozen=True)
class MapSpec:
    """Everything that defines a map (hashable; the fingerprint guards ``--resume``).

    ``stochastic=None`` is a deterministic map. ``control_rate_hz=None`` is the paper's
    continuous-time controller. ``start``: ``spinup`` (from rest, the paper's stick-slip)
    or ``equilibrium`` for the deterministic run.
    """

    controller: str
    rpm: tuple[float, ...]
    wob_kn: tuple[float, ...]
    stochastic: StochasticParams | None = None
    stochastic_label: str = ""
    realizations: int = 400
    percentile: float = 95.0
    duration_s: float = 150.0
    window_s: float = 60.0
    seed: int = 0
    config_path: str | None = None
    control_rate_hz: float | None = None
    start: str = "spinup"
    record_period_s: float = 0.01
    command_delay_periods: int | None = None  # None: the config's (the latency rule, docs/ros.md)

    def __post_init__(self) -> None:
        if not self.rpm or not self.wob_kn:
            raise ConfigError("the grid is empty")
        if self.n_points > MAX_POINTS:
            raise ConfigError(f"the grid has {self.n_points} points ({len(self.rpm)} x {len(self.wob_kn)}), "
                              f"more than {MAX_POINTS}: split it into several maps")
        if self.stochastic is not None:
            if not isinstance(self.realizations, int) or isinstance(self.realizations, bool) or self.realizations < 1:
                raise ConfigError(f"realizations must be an integer >= 1, got {self.realizations!r}")
            if self.realizations > MAX_REALIZATIONS:
                raise ConfigError(f"realizations = {self.realizations} is more than {MAX_REALIZATIONS}")
            if self.n_points * self.realizations > MAX_SEVERITIES:
                gb = self.n_points * self.realizations * 8 / 1e9
                raise ConfigError(f"{self.n_points} points x {self.realizations} realizations = "
                                  f"{self.n_points * self.realizations} severities ({gb:.1f} GB) is more than "
                                  f"{MAX_SEVERITIES} to hold: use fewer points or realizations")
            if not (0.0 < self.percentile <= 100.0):
                raise ConfigError(f"percentile must be in (0, 100], got {self.percentile:g}")
        if not (self.duration_s > 0 and math.isfinite(self.duration_s)) or self.duration_s > MAX_DURATION_S:
            raise ConfigError(f"duration must be in (0, {MAX_DURATION_S:g}] [s], got {self.duration_s:g}")
        if not (0 < self.window_s <= self.duration_s):
            raise ConfigError(f"window must be in (0, duration = {self.duration_s:g}] [s], got {self.window_s:g}")
        if self.start not in START_MODES:
            raise ConfigError(f"start must be one of {', '.join(START_MODES)}, got {self.start!r}")
        if self.control_rate_hz is not None and not (self.control_rate_hz > 0 and math.isfinite(self.control_rate_hz)):
            raise ConfigError(f"control rate must be > 0 and finite [Hz], got {self.control_rate_hz!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not (0 <= self.seed < 2**63):
            raise ConfigError(f"seed must be an integer in [0, 2^63), got {self.seed!r}")

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.rpm), len(self.wob_kn)

    @property
    def n_points(self) -> int:
        return len(self.rpm) * len(self.wob_kn)

    def indices(self, g: int) -> tuple[int, int]:
        return divmod(int(g), len(self.wob_kn))

    def base_config(self) -> TwinConfig:
        """The deterministic twin config (validated; raises ConfigError on bad input)."""
        return _base_config(self.config_path, self.controller, self.control_rate_hz, self.command_delay_periods)

    def point_config(self, g: int, base: TwinConfig | None = None) -> TwinConfig:
        """Deterministic config of grid point ``g`` (from ``base`` if given, else loaded)."""
        i, j = self.indices(g)
        return replace(base or self.base_config(), set_speed_rpm=self.rpm[i], wob_kn=self.wob_kn[j])

    def settings(self) -> dict[str, Any]:
        """JSON-able settings, including every parameter of the base config."""
        d = asdict(self)
        d["rpm"] = list(self.rpm)
        d["wob_kn"] = list(self.wob_kn)
        d["stochastic"] = None if self.stochastic is None else asdict(self.stochastic)
        base = self.base_config()
        d["twin_config"] = json.loads(json.dumps(asdict(base), default=str))
        d["grid_index"] = "g = i_rpm * n_wob + i_wob"
        d["random_stream"] = STREAM_DESCRIPTION
        return d

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.settings(), sort_keys=True).encode()).hexdigest()[:16]


@lru_cache(maxsize=8)
def _base_config(config_path: str | None, controller: str, control_rate_hz: float | None,
                 command_delay_periods: int | None = None) -> TwinConfig:
    from ..core.plugin import base_strategy, is_plugin  # a plug-in starts from stiff's parameters, sampled

    over: dict[str, Any] = {"strategy": base_strategy(controller)}
    if control_rate_hz is not None:
        over["control_rate_hz"] = float(control_rate_hz)
    if command_delay_periods is not None:
        if control_rate_hz is None and not is_plugin(controller):
            raise ConfigError("--command-delay-periods needs a sampled controller: add --control-rate-hz "
                              "(e.g. 100, the ROS twin's rate)")
        over["command_delay_periods"] = int(command_delay_periods)
    cfg = load_twin_config(config_path, over, continuous=control_rate_hz is None and not is_plugin(controller))
    return replace(cfg, stochastic=None)


def stochastic_from_arg(arg: str, config_path: str | None) -> StochasticParams:
    """``table3``, ``table4``, ``config`` (the nu1/nu2/a0m of --config, schema defaults where
    it has none) or a YAML file."""
    if arg == "config":
        path = config_path or config_dir() / "twin.yaml"
        p = check_params(load_params(path), where=str(path))
        return StochasticParams(p["nu1"], p["nu2"], p["a0m"])
    return load_stochastic(arg)
