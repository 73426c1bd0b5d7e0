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
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from .errors import ConfigError
from .params import NODE_ONLY_PARAMS, PARAMS_BY_NAME, STRATEGIES, TABLE3_CP, TABLE4_CP, defaults

__all__ = [
    "LAWS",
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
    "check_params",
    "ros_params_document",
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


_DEFAULT = defaults()  # dataclass defaults come from the one schema (params.py)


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
    ir_kg_m2: float = _DEFAULT["ir_kg_m2"]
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


LAWS: tuple[str, ...] = PARAMS_BY_NAME["bitrock_law"].choices


@dataclass(frozen=True)
class BitRockParams:
    """Bit-rock law: Eq. 5 (``law='eq5'``, Table 2 defaults) or a static-friction family.

    ``stribeck``: static ``mu_s``, Coulomb ``mu_c``, decay speed ``v_s_rad_s``, viscous
    ``viscous_s_rad``; ``linear``: ``mu_s`` weakening by ``gamma_s_rad`` per rad/s down to
    ``mu_min``. Both regularise sgn(w) as tanh(w / ``sign_eps_rad_s``). The formulas are in
    :mod:`drill_twin.core.bitrock`.
    """

    a0: float = _DEFAULT["a0"]
    a1: float = _DEFAULT["a1"]
    a2: float = _DEFAULT["a2"]
    a3: float = _DEFAULT["a3"]
    law: str = _DEFAULT["bitrock_law"]
    mu_s: float = _DEFAULT["mu_s"]
    mu_c: float = _DEFAULT["mu_c"]
    v_s_rad_s: float = _DEFAULT["v_s_rad_s"]
    viscous_s_rad: float = _DEFAULT["viscous_s_rad"]
    gamma_s_rad: float = _DEFAULT["gamma_s_rad"]
    mu_min: float = _DEFAULT["mu_min"]
    sign_eps_rad_s: float = _DEFAULT["sign_eps_rad_s"]

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ConfigError(f"bitrock_law '{self.law}': choose one of {', '.join(LAWS)}")
        for f, u in (("a0", "-"), ("a1", "s/rad"), ("a2", "s/rad"), ("a3", "s^2/rad^2"), ("mu_s", "-"), ("mu_c", "-"),
                     ("viscous_s_rad", "s/rad"), ("gamma_s_rad", "s/rad"), ("mu_min", "-")):
            _nonneg("bit_rock", f, getattr(self, f), u)
        _positive("bit_rock", "v_s_rad_s", self.v_s_rad_s, "rad/s")
        _positive("bit_rock", "sign_eps_rad_s", self.sign_eps_rad_s, "rad/s")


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


TABLE3 = StochasticParams(**TABLE3_CP)
TABLE4 = StochasticParams(**TABLE4_CP)


@dataclass(frozen=True)
class ControllerConfig:
    """Top-drive PI controller (stiff, SoftSpeed, ZTorque).

    ``control_period_s = 0`` is the paper's continuous-time controller; a positive value
    samples it with a zero-order hold. ``torque_limit_nm = inf`` is an ideal drive.
    ``delay_periods``: the command computed from sample k is applied over period k + delay_periods
    (the latency rule of docs/ros.md; sampled control only).
    """

    strategy: str = _DEFAULT["strategy"]
    kp: float = _DEFAULT["stiff.kp"]  # [N m s/rad]
    ki: float = _DEFAULT["stiff.ki"]  # [N m/rad]
    torque_limit_nm: float = math.inf
    control_period_s: float = 0.0
    mobility: float = _DEFAULT["ztorque.mobility"]  # ZTorque torque-feedback weight a [-]
    hp_tau_s: float = _DEFAULT["ztorque.hp_tau_s"]  # ZTorque high-pass time constant [s]
    delay_periods: int = 0  # command delay [control periods]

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
        if isinstance(self.delay_periods, bool) or not isinstance(self.delay_periods, int) or not (
                0 <= self.delay_periods <= 100):
            raise ConfigError(f"controller.delay_periods must be a whole number of control periods in [0, 100], "
                              f"got {self.delay_periods!r}")
        if self.delay_periods and not self.sampled:
            raise ConfigError(f"a command delay ({self.delay_periods} periods) needs a sampled controller: "
                              f"give a control rate (control_period_s > 0)")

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
    set_speed_rpm: float = _DEFAULT["set_speed_rpm"]
    wob_kn: float = _DEFAULT["wob_kn"]
    dt_s: float = _DEFAULT["dt_s"]
    seed: int = _DEFAULT["seed"]
    dmm_rate_hz: float = _DEFAULT["dmm_rate_hz"]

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


#: The largest config file read [bytes]: the shipped ones are ~1 kB; a YAML parse of 50 MB takes
#: minutes and gigabytes, so anything past this is refused before it is parsed.
MAX_CONFIG_BYTES = 256 * 1024


def _read_yaml(path: str | os.PathLike) -> Any:
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"config file not found: {p}")
    if not p.is_file():
        raise ConfigError(f"{p} is not a file (give a YAML file)")
    try:
        size = p.stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise ConfigError(f"{p} is {size} bytes, more than a config file holds (at most {MAX_CONFIG_BYTES} "
                              "bytes): is it the right file?")
        raw = p.read_bytes()
    except OSError as err:
        raise ConfigError(f"cannot read {p}: {err.strerror}") from err
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"{p} is not UTF-8 text (byte 0x{raw[err.start]:02x} at offset {err.start}); "
                          "save it as UTF-8") from err
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"{p} is not valid YAML: {str(err).splitlines()[0]}") from err
    except RecursionError as err:
        raise ConfigError(f"{p} is nested too deeply to be a config file") from err


def _flatten(d: Mapping[Any, Any], prefix: str = "", where: str = "parameters") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if not isinstance(k, str) or not k:
            raise ConfigError(f"{where}: parameter names must be non-empty strings, got {k!r}")
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + ".", where))
        else:
            out[key] = v
    return out


def load_params(path: str | os.PathLike, node_names: tuple[str, ...] = ("plant_node", "controller_node")) -> dict[str, Any]:
    """Read a ROS 2 params file or a plain YAML mapping as flat dotted keys.

    In a params file, ``/**`` comes first, then the sections of ``node_names`` (with or
    without a namespace) in that order; later sections win. Values are returned as
    written; :func:`twin_config` checks names, types and ranges.
    """
    data = _read_yaml(path)
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a mapping at the top level (name: value lines), got {type(data).__name__}")
    sections = {k: v for k, v in data.items() if isinstance(v, Mapping) and "ros__parameters" in v}
    if not sections:
        return _resolve_relative(_flatten(data, where=str(path)), path)
    stray = [str(k) for k in data if k not in sections]
    if stray:
        raise ConfigError(f"{path}: a ROS params file holds only node sections (NODE: ros__parameters: ...); "
                          f"move {', '.join(map(repr, stray))} under one (e.g. '/**')")
    out: dict[str, Any] = {}
    order = ["/**"] + [k for n in node_names for k in sections if str(k).split("/")[-1] == n]
    for key in order:
        if key in sections:
            body = sections[key]["ros__parameters"]
            if body is None:
                continue
            if not isinstance(body, Mapping):
                raise ConfigError(f"{path}: '{key}: ros__parameters' must be a mapping of parameters, "
                                  f"got {type(body).__name__}")
            out.update(_flatten(body, where=str(path)))
    return _resolve_relative(out, path)


def _resolve_relative(params: dict[str, Any], path: str | os.PathLike) -> dict[str, Any]:
    """A relative ``string_config_file`` is taken from the params file's directory when it is there."""
    sf = params.get("string_config_file")
    if isinstance(sf, str) and sf and not Path(sf).is_absolute():
        beside = Path(path).resolve().parent / sf
        if beside.is_file():
            params["string_config_file"] = str(beside)
    return params


def _number(where: str, name: str, value: Any, unit: str, kind: type = float) -> Any:
    """A finite number from a YAML value (ints for ``kind=int``), else ConfigError naming the field."""
    pre = f"{where}: " if where else ""
    bad = ConfigError(f"{pre}{name} must be a finite {'integer' if kind is int else 'number'} [{unit}], got {value!r}")
    if isinstance(value, bool) or value is None:
        raise bad
    if isinstance(value, str):
        try:
            value = float(value.strip())  # YAML 1.1 reads 1e3 (no dot) as a string
        except ValueError:
            raise bad from None
    if not isinstance(value, (int, float)):
        raise bad
    if isinstance(value, float) and not math.isfinite(value):
        raise bad
    if kind is int:
        if isinstance(value, float) and value != int(value):
            raise bad
        return int(value)
    return float(value)


def _unknown_key(where: str | None, key: str, known: Iterable[str], what: str = "key") -> ConfigError:
    """An error naming an unknown key, with the closest known one suggested (case-insensitive)."""
    import difflib

    known = list(known)
    lower = {k.lower(): k for k in known}
    close = difflib.get_close_matches(key.lower(), list(lower), n=1, cutoff=0.6)
    pre = f"{where}: " if where else ""
    if close:
        return ConfigError(f"{pre}unknown {what} '{key}': did you mean '{lower[close[0]]}'?")
    listing = "see config/twin.yaml for every parameter" if what == "parameter" else f"known: {', '.join(known)}"
    return ConfigError(f"{pre}unknown {what} '{key}' ({listing})")


_SECTION_KEYS = {"name": "", "do_m": "m", "di_m": "m", "length_m": "m", "elements": "-"}
_STRING_KEYS = {"shear_modulus_pa": "Pa", "density_kg_m3": "kg/m^3", "bit_radius_m": "m",
                "rayleigh_alpha_per_s": "1/s", "rayleigh_beta_s": "s"}


def _section(where: str, d: Any, default_name: str, is_bit: bool) -> Section:
    keys = ("do_m", "di_m", "length_m") if is_bit else ("name", "do_m", "di_m", "length_m", "elements")
    if not isinstance(d, Mapping):
        raise ConfigError(f"{where} must be a mapping with {', '.join(keys)}, got {d!r}")
    for k in d:
        if str(k) not in keys and not (is_bit and k == "name"):
            raise _unknown_key(where, str(k), keys)
    missing = [k for k in ("do_m", "di_m", "length_m") if k not in d]
    if missing:
        raise ConfigError(f"{where} lacks {', '.join(missing)} [m]")
    vals = {k: _number(where, k, d[k], "m") for k in ("do_m", "di_m", "length_m")}
    elements = 1 if is_bit or "elements" not in d else _number(where, "elements", d["elements"], "-", int)
    name = "bit" if is_bit else d.get("name", default_name)
    if not isinstance(name, (str, int, float)) or isinstance(name, bool):
        raise ConfigError(f"{where}: name must be text, got {name!r}")
    return Section(name=str(name), elements=elements, **vals)


def load_string_config(path: str | os.PathLike | None = None, *, ir_kg_m2: float | None = None,
                       n_pipe_elements: int | None = None) -> StringConfig:
    """Build a :class:`StringConfig` from a YAML file (default: Table 1).

    ``ir_kg_m2`` defaults to the schema's (:data:`drill_twin.params.PARAMS`). Every field
    is checked: unknown keys (with a close match suggested), types, finiteness. A file is
    read and checked once (while its size and modification time stay the same): every
    :func:`twin_config` after the first reuses it.
    """
    path = Path(path) if path else config_dir() / "drill_string.yaml"
    try:
        st = path.stat()
        key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    except OSError:
        key = None
    sections, bit, extra = _string_file(*key) if key is not None and path.is_file() else _parse_string_file(path)
    ir = PARAMS_BY_NAME["ir_kg_m2"].default if ir_kg_m2 is None else ir_kg_m2
    cfg = StringConfig(sections=sections, bit=bit, ir_kg_m2=_number("string", "ir_kg_m2", ir, "kg m^2"), **extra)
    return cfg.with_pipe_elements(n_pipe_elements) if n_pipe_elements else cfg


@lru_cache(maxsize=32)
def _string_file(resolved: str, _mtime_ns: int, _size: int) -> tuple[tuple[Section, ...], Section, dict[str, Any]]:
    return _parse_string_file(Path(resolved))


def _parse_string_file(path: Path) -> tuple[tuple[Section, ...], Section, dict[str, Any]]:
    data = _read_yaml(path)
    if not isinstance(data, Mapping) or "sections" not in data or "bit" not in data:
        raise ConfigError(f"{path}: a string config needs 'sections' and 'bit' (see config/drill_string.yaml)")
    known = ("sections", "bit", "lumping", *_STRING_KEYS)
    for k in data:
        if str(k) not in known:
            raise _unknown_key(str(path), str(k), known)
    secs = data["sections"]
    if not isinstance(secs, list) or not secs:
        raise ConfigError(f"{path}: 'sections' must be a non-empty list of sections (do_m, di_m, length_m, elements)")
    sections = tuple(_section(f"{path}: sections[{i}]", s, f"section {i}", False) for i, s in enumerate(secs))
    bit = _section(f"{path}: bit", data["bit"], "bit", True)
    extra: dict[str, Any] = {k: _number(str(path), k, data[k], u) for k, u in _STRING_KEYS.items() if k in data}
    if "lumping" in data:
        if not isinstance(data["lumping"], str):
            raise ConfigError(f"{path}: lumping must be 'node' or 'half', got {data['lumping']!r}")
        extra["lumping"] = data["lumping"]
    return sections, bit, extra


_STOCHASTIC_KEYS = ("nu1", "nu2", "a0m")


def load_stochastic(spec: str | os.PathLike) -> StochasticParams:
    """``table3``, ``table4`` or a YAML file with nu1, nu2, a0m (plain or ROS params).

    The file may hold other twin parameters too (e.g. a ``calibrate`` output); each is
    checked as :func:`twin_config` checks it.
    """
    s = str(spec)
    if s.lower() == "table3":
        return TABLE3
    if s.lower() == "table4":
        return TABLE4
    if not Path(s).exists():
        raise ConfigError(f"stochastic parameters file not found: {s} (give table3, table4 or a YAML file with "
                          "nu1, nu2, a0m)")
    raw = load_params(s)
    missing = [k for k in _STOCHASTIC_KEYS if k not in raw]
    if missing:
        raise ConfigError(f"{s}: stochastic file lacks {', '.join(missing)} (use table3, table4 or a YAML with nu1, nu2, a0m)")
    p = _typed(raw, where=s)
    return StochasticParams(nu1=p["nu1"], nu2=p["nu2"], a0m=p["a0m"])


def _ignored_param(name: str) -> bool:
    """Names a params file may hold that are not the twin's: ROS's own and the nodes' own."""
    return name in NODE_ONLY_PARAMS or name.startswith("qos_overrides.")


def ros_params_document(path: str | os.PathLike) -> dict[str, Any]:
    """The YAML document to hand the nodes as ``--params-file``, from a params file of either shape.

    A plain mapping is wrapped in ``/**: ros__parameters:``; a ROS params file keeps its
    sections. A schema parameter of type float written as an integer (``wob_kn: 245``,
    which rclpy refuses for a double) becomes a float, so the nodes take every file
    ``simulate --config`` takes.
    """
    data = _read_yaml(path)
    load_params(path)  # the shape checks, with their messages
    if data is None:
        data = {}
    sections = {k: v for k, v in data.items() if isinstance(v, Mapping) and "ros__parameters" in v}
    doc = sections if sections else {"/**": {"ros__parameters": data}}

    def fix(d: Mapping[str, Any], prefix: str) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in d.items():
            name = f"{prefix}{k}"
            if isinstance(v, Mapping):
                out[k] = fix(v, name + ".")
                continue
            spec = PARAMS_BY_NAME.get(name)
            if spec is not None and spec.type is float and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            out[k] = v
        return out

    return {str(k): {**v, "ros__parameters": fix(v["ros__parameters"] or {}, "")} for k, v in doc.items()}


def check_params(params: Mapping[str, Any], where: str | None = None) -> dict[str, Any]:
    """Check flat parameters as :func:`twin_config` does (names, types, ranges); ``where``
    (e.g. the file) starts each message. Returns the schema defaults updated with them, typed."""
    return _typed(params, where)


def _typed(params: Mapping[str, Any], where: str | None = None) -> dict[str, Any]:
    """The schema's defaults updated with ``params``, each checked: name, type, finiteness, range.

    An unknown name is an error (with the closest schema name suggested); ROS's own and
    the nodes' own parameters (:data:`drill_twin.params.NODE_ONLY_PARAMS`) pass unchecked.
    """
    pre = f"{where}: " if where else ""
    out = defaults()
    for k, v in params.items():
        spec = PARAMS_BY_NAME.get(k)
        if spec is None:
            if _ignored_param(str(k)):
                continue
            raise _unknown_key(where, str(k), PARAMS_BY_NAME, "parameter")
        if spec.type is bool:
            if not isinstance(v, bool):
                raise ConfigError(f"{pre}parameter {k} must be bool (true or false), got {v!r}")
            out[k] = v
        elif spec.type is int or spec.type is float:
            out[k] = _number(where, f"parameter {k}", v, spec.unit or "-", spec.type)
        else:
            if not isinstance(v, str):
                raise ConfigError(f"{pre}parameter {k} must be text (str), got {v!r}")
            out[k] = v
        if spec.min is not None and spec.type in (int, float) and not (spec.min <= out[k] <= spec.max):
            raise ConfigError(f"{pre}parameter {k} = {out[k]} [{spec.unit}] is outside [{spec.min}, {spec.max}]")
        if spec.choices and out[k] not in spec.choices:
            raise ConfigError(f"{pre}parameter {k} = '{out[k]}': choose one of {', '.join(spec.choices)}")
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
        delay_periods=0 if continuous else int(p["command_delay_periods"]),
    )
    stoch = StochasticParams(p["nu1"], p["nu2"], p["a0m"]) if p["stochastic"] else None
    return TwinConfig(
        string=string,
        bitrock=BitRockParams(p["a0"], p["a1"], p["a2"], p["a3"], law=p["bitrock_law"], mu_s=p["mu_s"], mu_c=p["mu_c"],
                              v_s_rad_s=p["v_s_rad_s"], viscous_s_rad=p["viscous_s_rad"],
                              gamma_s_rad=p["gamma_s_rad"], mu_min=p["mu_min"], sign_eps_rad_s=p["sign_eps_rad_s"]),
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
