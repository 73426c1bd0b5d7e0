"""The YAML loaders that feed the dataclasses of :mod:`.types`.

The same files feed the ROS nodes (``--params-file``) and the CLIs (``--config``):
:func:`load_params` flattens a ROS 2 params file (``/**: ros__parameters: ...``) or a
plain mapping into dotted keys, and :func:`twin_config` turns such a flat dict into
:class:`~.types.TwinConfig`. A file over :data:`MAX_CONFIG_BYTES` is refused before it is parsed.
"""

from __future__ import annotations

import math
import os
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from ..errors import ConfigError
from ..params import NODE_ONLY_PARAMS, PARAMS_BY_NAME, defaults
from .types import (TABLE3, TABLE4, BitRockParams, ControllerConfig, Section, StochasticParams, StringConfig,
                    TwinConfig)

__all__ = ["MAX_CONFIG_BYTES", "config_dir", "load_params", "check_params", "ros_params_document",
           "load_string_config", "load_stochastic", "twin_config", "load_twin_config"]


def config_dir() -> Path:
    """The directory holding the packaged config files.

    Source tree first (``<repo>/config``), then an installed ``share/drill_twin/config``
    (``pip install .`` or colcon), then the ament index when available.
    """
    here = Path(__file__).resolve().parents[2] / "config"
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
