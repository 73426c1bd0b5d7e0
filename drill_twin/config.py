"""Frozen, validated configuration dataclasses and the YAML loaders that feed them.

The same files feed the ROS nodes (``--params-file``) and the CLIs (``--config``):
:func:`load_params` flattens a ROS 2 params file (``/**: ros__parameters: ...``) or a
plain mapping into dotted keys, and :func:`twin_config` turns such a flat dict into
:class:`TwinConfig`. Units are SI unless the field name says otherwise.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

import yaml

from .errors import ConfigError
from .params import PARAMS_BY_NAME, STRATEGIES, defaults

__all__ = [
    "Section",
    "StringConfig",
    "BitRockParams",
    "StochasticParams",
    "ControllerConfig",
    "TwinConfig",
    "TABLE3",
    "TABLE4",
    "config_dir",
    "load_params",
    "load_string_config",
    "load_stochastic",
    "twin_config",
    "load_twin_config",
]


def _positive(owner: str, name: str, value: float, unit: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{owner}.{name} must be a positive finite number [{unit}], got {value!r}")


def _nonneg(owner: str, name: str, value: float, unit: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ConfigError(f"{owner}.{name} must be >= 0 and finite [{unit}], got {value!r}")


@dataclass(frozen=True)
class Section:
    """One drill-string section (Table 1 row)."""

    name: str
    do_m: float
    di_m: float
    length_m: float
    elements: int = 1

    def __post_init__(self) -> None:
        for f, u in (("do_m", "m"), ("length_m", "m")):
            _positive(f"section '{self.name}'", f, getattr(self, f), u)
        _nonneg(f"section '{self.name}'", "di_m", self.di_m, "m")
        if self.di_m >= self.do_m:
            raise ConfigError(f"section '{self.name}': di_m ({self.di_m}) must be smaller than do_m ({self.do_m})")
        if not isinstance(self.elements, int) or self.elements < 1:
            raise ConfigError(f"section '{self.name}': elements must be an integer >= 1, got {self.elements!r}")

    @property
    def polar_moment_m4(self) -> float:
        """J = pi/32 (Do^4 - Di^4) [m^4]."""
        return math.pi / 32.0 * (self.do_m**4 - self.di_m**4)


@dataclass(frozen=True)
class StringConfig:
    """Drill string geometry, material and damping (Table 1), plus the top-drive inertia."""

    sections: tuple[Section, ...]
    bit: Section
    shear_modulus_pa: float = 85.3e9
    density_kg_m3: float = 7850.0
    bit_radius_m: float = 0.108
    rayleigh_alpha_per_s: float = 0.25
    rayleigh_beta_s: float = 0.01
    ir_kg_m2: float = 900.0
    lumping: str = "node"

    def __post_init__(self) -> None:
        if self.lumping not in ("node", "half"):
            raise ConfigError(f"string.lumping must be 'node' (the paper's Eq. 2) or 'half', got {self.lumping!r}")
        if not self.sections:
            raise ConfigError("string config needs at least one section")
        for f, u in (("shear_modulus_pa", "Pa"), ("density_kg_m3", "kg/m^3"), ("bit_radius_m", "m"), ("ir_kg_m2", "kg m^2")):
            _positive("string", f, getattr(self, f), u)
        _nonneg("string", "rayleigh_alpha_per_s", self.rayleigh_alpha_per_s, "1/s")
        _nonneg("string", "rayleigh_beta_s", self.rayleigh_beta_s, "s")

    def with_pipe_elements(self, n: int) -> "StringConfig":
        """Same string with the first (drill-pipe) section split into ``n`` elements."""
        first = replace(self.sections[0], elements=int(n))
        return replace(self, sections=(first,) + self.sections[1:])

    @property
    def pipe_impedance(self) -> float:
        """Drill-pipe torsional impedance Z = J_p sqrt(rho G) [N m s/rad] (Eq. 9)."""
        return self.sections[0].polar_moment_m4 * math.sqrt(self.density_kg_m3 * self.shear_modulus_pa)


@dataclass(frozen=True)
class BitRockParams:
    """Bit-rock law of Eq. 5 (Table 2 defaults)."""

    a0: float = 0.2290
    a1: float = 0.4687
    a2: float = 8.0031
    a3: float = 4.2250

    def __post_init__(self) -> None:
        for f, u in (("a0", "-"), ("a1", "s/rad"), ("a2", "s/rad"), ("a3", "s^2/rad^2")):
            _nonneg("bit_rock", f, getattr(self, f), u)


@dataclass(frozen=True)
class StochasticParams:
    """Coupled-process parameters (Eq. 14-18): A0(t) = a0m (h + H(t))^2."""

    nu1: float
    nu2: float
    a0m: float

    def __post_init__(self) -> None:
        _positive("stochastic", "nu1", self.nu1, "s^2/rad^2")
        _positive("stochastic", "nu2", self.nu2, "s/rad")
        _nonneg("stochastic", "a0m", self.a0m, "-")
        bound = math.sqrt(2.0 * self.nu1)
        if self.nu2 >= bound:
            raise ConfigError(
                f"stochastic.nu2 = {self.nu2} s/rad must be below sqrt(2 nu1) = {bound:.6g} s/rad "
                f"(else h = sqrt(1 - nu2^2/(2 nu1)) is not real); lower nu2 or raise nu1"
            )

    @property
    def variance(self) -> float:
        """Stationary variance of H: nu2^2 / (2 nu1) [-]."""
        return self.nu2**2 / (2.0 * self.nu1)

    @property
    def h(self) -> float:
        """h = sqrt(1 - nu2^2/(2 nu1)), so that E[(h + H)^2] = 1."""
        return math.sqrt(1.0 - self.variance)


TABLE3 = StochasticParams(nu1=0.3220, nu2=0.0368, a0m=0.2150)
TABLE4 = StochasticParams(nu1=0.0317, nu2=0.0167, a0m=0.2290)


@dataclass(frozen=True)
class ControllerConfig:
    """Top-drive PI controller (stiff, SoftSpeed, ZTorque).

    ``control_period_s = 0`` is the paper's continuous-time controller; a positive value
    samples it with a zero-order hold. ``torque_limit_nm = inf`` is an ideal drive.
    """

    strategy: str = "stiff"
    kp: float = 120e3  # [N m s/rad]
    ki: float = 120e3  # [N m/rad]
    torque_limit_nm: float = math.inf
    control_period_s: float = 0.0
    mobility: float = 0.25  # ZTorque torque-feedback weight a [-]
    hp_tau_s: float = 20.0  # ZTorque high-pass time constant [s]

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ConfigError(f"unknown controller '{self.strategy}': choose one of {', '.join(STRATEGIES)}")
        _nonneg("controller", "kp", self.kp, "N m s/rad")
        _nonneg("controller", "ki", self.ki, "N m/rad")
        _nonneg("controller", "control_period_s", self.control_period_s, "s")
        if not (self.torque_limit_nm > 0):
            raise ConfigError(f"controller.torque_limit_nm must be > 0 [N m] (inf = unlimited), got {self.torque_limit_nm!r}")
        _nonneg("controller", "mobility", self.mobility, "-")
        _positive("controller", "hp_tau_s", self.hp_tau_s, "s")

    @property
    def sampled(self) -> bool:
        return self.control_period_s > 0.0


@dataclass(frozen=True)
class TwinConfig:
    """Everything one run of the twin needs."""

    string: StringConfig
    bitrock: BitRockParams = field(default_factory=BitRockParams)
    stochastic: StochasticParams | None = None
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    set_speed_rpm: float = 120.0
    wob_kn: float = 245.0
    dt_s: float = 1e-3
    seed: int = 0
    dmm_rate_hz: float = 50.0

    def __post_init__(self) -> None:
        _nonneg("twin", "set_speed_rpm", self.set_speed_rpm, "rpm")
        _nonneg("twin", "wob_kn", self.wob_kn, "kN")
        _positive("twin", "dt_s", self.dt_s, "s")
        _positive("twin", "dmm_rate_hz", self.dmm_rate_hz, "Hz")
        if self.controller.sampled:
            ratio = self.controller.control_period_s / self.dt_s
            if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
                raise ConfigError(
                    f"control period {self.controller.control_period_s} s must be a whole multiple of dt_s = {self.dt_s} s"
                )

    @property
    def omega_set(self) -> float:
        """Set speed [rad/s]."""
        return self.set_speed_rpm * math.pi / 30.0

    @property
    def wob_n(self) -> float:
        return self.wob_kn * 1e3


# --------------------------------------------------------------------------- loading
def config_dir() -> Path:
    """The directory holding the packaged config files.

    Source tree first (``<repo>/config``), then an installed ``share/drill_twin/config``
    (``pip install .`` or colcon), then the ament index when available.
    """
    here = Path(__file__).resolve().parent.parent / "config"
    if (here / "drill_string.yaml").is_file():
        return here
    import sys

    for prefix in (sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        cand = Path(prefix) / "share" / "drill_twin" / "config"
        if prefix and (cand / "drill_string.yaml").is_file():
            return cand
    raise ConfigError("cannot find drill_twin's config directory (config/drill_string.yaml); reinstall the package")


def _read_yaml(path: str | os.PathLike) -> Any:
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file not found: {p}")
    try:
        with p.open() as fh:
            return yaml.safe_load(fh)
    except yaml.YAMLError as err:
        raise ConfigError(f"{p} is not valid YAML: {str(err).splitlines()[0]}") from err


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def load_params(path: str | os.PathLike, node_names: tuple[str, ...] = ("plant_node", "controller_node")) -> dict[str, Any]:
    """Read a ROS 2 params file or a plain YAML mapping as flat dotted keys.

    In a params file, ``/**`` comes first, then the sections of ``node_names`` (with or
    without a namespace) in that order; later sections win.
    """
    data = _read_yaml(path)
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    sections = {k: v for k, v in data.items() if isinstance(v, Mapping) and "ros__parameters" in v}
    if not sections:
        return _flatten(data)
    out: dict[str, Any] = {}
    order = ["/**"] + [k for n in node_names for k in sections if k.split("/")[-1] == n]
    for key in order:
        if key in sections:
            out.update(_flatten(sections[key]["ros__parameters"] or {}))
    return out


def load_string_config(path: str | os.PathLike | None = None, *, ir_kg_m2: float = 900.0,
                       n_pipe_elements: int | None = None) -> StringConfig:
    """Build a :class:`StringConfig` from a YAML file (default: Table 1)."""
    path = Path(path) if path else config_dir() / "drill_string.yaml"
    data = _read_yaml(path)
    if not isinstance(data, Mapping) or "sections" not in data or "bit" not in data:
        raise ConfigError(f"{path}: a string config needs 'sections' and 'bit' (see config/drill_string.yaml)")
    try:
        sections = tuple(Section(**{**s, "name": str(s.get("name", f"section {i}"))}) for i, s in enumerate(data["sections"]))
        bit = Section(name="bit", **{k: v for k, v in data["bit"].items() if k != "name"})
        extra = {k: float(data[k]) for k in ("shear_modulus_pa", "density_kg_m3", "bit_radius_m",
                                             "rayleigh_alpha_per_s", "rayleigh_beta_s") if k in data}
        if "lumping" in data:
            extra["lumping"] = str(data["lumping"])
    except TypeError as err:
        raise ConfigError(f"{path}: {err}") from err
    cfg = StringConfig(sections=sections, bit=bit, ir_kg_m2=float(ir_kg_m2), **extra)
    return cfg.with_pipe_elements(n_pipe_elements) if n_pipe_elements else cfg


def load_stochastic(spec: str | os.PathLike) -> StochasticParams:
    """``table3``, ``table4`` or a YAML file with nu1, nu2, a0m (plain or ROS params)."""
    s = str(spec)
    if s.lower() == "table3":
        return TABLE3
    if s.lower() == "table4":
        return TABLE4
    p = load_params(s)
    missing = [k for k in ("nu1", "nu2", "a0m") if k not in p]
    if missing:
        raise ConfigError(f"{s}: stochastic file lacks {', '.join(missing)} (use table3, table4 or a YAML with nu1, nu2, a0m)")
    return StochasticParams(nu1=float(p["nu1"]), nu2=float(p["nu2"]), a0m=float(p["a0m"]))


def _typed(params: Mapping[str, Any]) -> dict[str, Any]:
    out = defaults()
    for k, v in params.items():
        spec = PARAMS_BY_NAME.get(k)
        if spec is None:
            continue  # e.g. use_sim_time, node-specific extras
        try:
            if spec.type is bool:
                if not isinstance(v, bool):
                    raise TypeError
                out[k] = v
            elif spec.type is int:
                if isinstance(v, bool) or float(v) != int(v):
                    raise TypeError
                out[k] = int(v)
            elif spec.type is float:
                out[k] = float(v)
            else:
                out[k] = str(v)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"parameter {k} must be {spec.type.__name__}, got {v!r}") from err
        if spec.min is not None and spec.type in (int, float) and not (spec.min <= out[k] <= spec.max):
            raise ConfigError(f"parameter {k} = {out[k]} [{spec.unit}] is outside [{spec.min}, {spec.max}]")
        if spec.choices and out[k] not in spec.choices:
            raise ConfigError(f"parameter {k} = '{out[k]}': choose one of {', '.join(spec.choices)}")
    return out


def twin_config(params: Mapping[str, Any] | None = None, *, continuous: bool = False) -> TwinConfig:
    """Build a :class:`TwinConfig` from flat parameters (missing keys take the defaults).

    ``continuous=True`` gives the paper's continuous-time controller; otherwise the
    controller is sampled at ``control_rate_hz``.
    """
    p = _typed(params or {})
    string = load_string_config(p["string_config_file"] or None, ir_kg_m2=p["ir_kg_m2"],
                                n_pipe_elements=p["n_pipe_elements"])
    strat = p["strategy"]
    ctrl = ControllerConfig(
        strategy=strat,
        kp=p[f"{strat}.kp"],
        ki=p[f"{strat}.ki"],
        torque_limit_nm=p["torque_limit_nm"] or math.inf,
        control_period_s=0.0 if continuous else 1.0 / p["control_rate_hz"],
        mobility=p["ztorque.mobility"],
        hp_tau_s=p["ztorque.hp_tau_s"],
    )
    stoch = StochasticParams(p["nu1"], p["nu2"], p["a0m"]) if p["stochastic"] else None
    return TwinConfig(
        string=string,
        bitrock=BitRockParams(p["a0"], p["a1"], p["a2"], p["a3"]),
        stochastic=stoch,
        controller=ctrl,
        set_speed_rpm=p["set_speed_rpm"],
        wob_kn=p["wob_kn"],
        dt_s=p["dt_s"],
        seed=p["seed"],
        dmm_rate_hz=p["dmm_rate_hz"],
    )


def load_twin_config(path: str | os.PathLike | None = None, overrides: Mapping[str, Any] | None = None,
                     *, continuous: bool = False) -> TwinConfig:
    """:func:`twin_config` from a params file (default ``config/twin.yaml``) plus overrides."""
    params = load_params(path or config_dir() / "twin.yaml")
    params.update(overrides or {})
    return twin_config(params, continuous=continuous)
