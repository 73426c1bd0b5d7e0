"""Units of field logs: the names the CLIs accept, their exact factors to SI, the spellings
logs use, and the units a bag records per topic. No rclpy here.

Surface systems and downhole tools log in rpm, kft.lbf, klbf, kN.m ...; the twin works in
SI (rad/s, N m, N). :data:`UNITS` holds, per quantity, each accepted unit name and its
exact factor to SI (1 lbf = 0.45359237 kg x 9.80665 m/s^2 and 1 ft = 0.3048 m by
definition). :func:`canonical_unit` maps the spellings found in LAS, WITSML, DLIS and CSV
headers (``RPM``, ``kft-lbf``, ``KNM``, ``N m`` ...) onto those names.

A bag made by ``drill-twin bag import`` records the unit the file stated for each topic
in its rosbag2 ``custom_data`` (``unit:/dmm/tob: kft.lbf``), in ``metadata.yaml`` and in
the MCAP file's ``rosbag2`` metadata record; :func:`topic_units` reads them back.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

__all__ = ["LBF_N", "FT_M", "UNITS", "TIME_UNITS_NS", "canonical_unit", "quantity_of", "factor_to_si",
           "time_unit_ns", "unit_key", "units_custom_data", "topic_units", "resolve_unit"]

#: 1 lbf [N], exact: the pound (0.45359237 kg) times standard gravity (9.80665 m/s^2).
LBF_N = 0.45359237 * 9.80665
#: 1 ft [m], exact.
FT_M = 0.3048

#: quantity -> unit name -> factor to SI (rad/s, N m, N).
UNITS: dict[str, dict[str, float]] = {
    "bit speed": {"rad/s": 1.0, "rpm": math.pi / 30.0},
    "TOB": {"N.m": 1.0, "kN.m": 1e3, "ft.lbf": FT_M * LBF_N, "kft.lbf": 1e3 * FT_M * LBF_N},
    "WOB": {"N": 1.0, "kN": 1e3, "lbf": LBF_N, "klbf": 1e3 * LBF_N},
}

#: time unit name -> nanoseconds
TIME_UNITS_NS: dict[str, int] = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1, "min": 60_000_000_000,
                                 "h": 3_600_000_000_000}

# spellings (lower case, spaces and '-', '*', '_' and '.' taken out) -> unit name
_ALIASES: dict[str, str] = {
    "rad/s": "rad/s", "rad/sec": "rad/s", "rads": "rad/s", "rads1": "rad/s", "rad/s1": "rad/s",
    "rpm": "rpm", "rev/min": "rpm", "r/min": "rpm", "c/min": "rpm", "revmin": "rpm", "1/min": "rpm", "u/min": "rpm",
    "nm": "N.m", "newtonmeter": "N.m", "newtonmetre": "N.m", "knm": "kN.m",
    "ftlbf": "ft.lbf", "ftlb": "ft.lbf", "ftlbs": "ft.lbf", "lbfft": "ft.lbf", "lbft": "ft.lbf", "ftlbsf": "ft.lbf",
    "kftlbf": "kft.lbf", "kftlb": "kft.lbf", "kftlbs": "kft.lbf", "klbfft": "kft.lbf", "kipft": "kft.lbf",
    "ftkip": "kft.lbf", "kftlbsf": "kft.lbf", "1000ftlbf": "kft.lbf", "1000ftlb": "kft.lbf",
    "n": "N", "newton": "N", "kn": "kN", "kilonewton": "kN",
    "lbf": "lbf", "klbf": "klbf", "kip": "klbf", "kips": "klbf", "1000lbf": "klbf", "kilolbf": "klbf",
}
# time units: matched whole (lower case), never after stripping ('N.s' is not 'ns')
_TIME_ALIASES: dict[str, str] = {
    "s": "s", "sec": "s", "secs": "s", "second": "s", "seconds": "s", "ms": "ms", "msec": "ms", "us": "us",
    "usec": "us", "\u00b5s": "us", "ns": "ns", "nsec": "ns", "min": "min", "mins": "min", "h": "h", "hr": "h",
    "hour": "h",
}
_STRIP = re.compile(r"[\s\-_*.\u00b7]+")


def canonical_unit(text: str) -> str | None:
    """The unit name for a spelling found in a log (``'KFT.LBF'`` -> ``'kft.lbf'``,
    ``'N m'`` -> ``'N.m'``, ``'RPM'`` -> ``'rpm'``, ``'s'`` -> ``'s'``); None when unknown."""
    t = text.strip().strip("[]()").strip()
    if not t:
        return None
    for names in UNITS.values():
        if t in names:
            return t
    if t.lower() in _TIME_ALIASES:
        return _TIME_ALIASES[t.lower()]
    return _ALIASES.get(_STRIP.sub("", t.lower()).replace("^-1", "1").replace("-1", "1"))


def quantity_of(unit: str) -> str | None:
    """The quantity (``'bit speed'``, ``'TOB'``, ``'WOB'``, ``'time'``) of a unit name; None if none."""
    for q, names in UNITS.items():
        if unit in names:
            return q
    return "time" if unit in TIME_UNITS_NS else None


def factor_to_si(quantity: str, unit: str) -> float:
    """The exact factor from ``unit`` to SI for ``quantity`` (KeyError when it has no such unit)."""
    return UNITS[quantity][unit]


def time_unit_ns(text: str) -> int | None:
    """Nanoseconds per ``text`` when it spells a time unit (``'S'``, ``'ms'``, ``'sec'``), else None."""
    u = canonical_unit(text)
    return TIME_UNITS_NS.get(u) if u else None


_KEY = "unit:"


def unit_key(topic: str) -> str:
    """The rosbag2 ``custom_data`` key holding a topic's unit (``unit:/dmm/tob``)."""
    return _KEY + "/" + topic.lstrip("/")


def units_custom_data(units: dict[str, str]) -> dict[str, str]:
    """``custom_data`` entries for topic -> unit text (topics with no unit left out)."""
    return {unit_key(t): u for t, u in units.items() if u}


def topic_units(bag: str | os.PathLike[str]) -> dict[str, str]:
    """Absolute topic name -> unit text recorded in a bag (``{}`` when it records none).

    Read from a rosbag2 directory's ``metadata.yaml`` ``custom_data``, else from the
    ``rosbag2`` metadata record of a bare ``.mcap`` (what rosbag2's MCAP writer and ours
    put there). A bag that records nothing, or whose metadata cannot be read, gives ``{}``.
    """
    p = Path(bag)
    custom: object = None
    if p.is_dir() and (p / "metadata.yaml").is_file():
        from .rosbag2meta import read_metadata

        try:
            custom = read_metadata(p).get("custom_data")
        except Exception:  # noqa: BLE001 - a damaged metadata.yaml: the reader reports it
            custom = None
    elif p.is_file() and p.suffix == ".mcap":
        custom = _mcap_custom_data(p)
    if not isinstance(custom, dict):
        return {}
    return {k[len(_KEY):]: str(v) for k, v in custom.items() if isinstance(k, str) and k.startswith(_KEY) and v}


def _mcap_custom_data(path: Path) -> object:
    import yaml
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            for rec in make_reader(fh).iter_metadata():
                if rec.name == "rosbag2":
                    doc = yaml.safe_load(rec.metadata.get("serialized_metadata", "") or "")
                    if isinstance(doc, dict) and isinstance(doc.get("rosbag2_bagfile_information"), dict):
                        doc = doc["rosbag2_bagfile_information"]  # wrapped as in metadata.yaml
                    return doc.get("custom_data") if isinstance(doc, dict) else None  # rosbag2's: unwrapped
    except Exception:  # noqa: BLE001 - no summary (a killed file) or no record: no units
        return None
    return None


_SI = {"bit speed": "rad/s", "TOB": "N.m", "WOB": "N"}


def resolve_unit(quantity: str, given: str | None, flag: str, recorded: str | None, topic: str) -> tuple[str, str]:
    """The unit to read ``topic`` (a ``quantity`` of :data:`UNITS`) in, and a line for the user.

    ``given``: the CLI's ``flag`` (None when left out); ``recorded``: the unit the bag
    records for the topic (None when it records none). The recorded unit is used unless
    a flag is given; a flag that names another unit than a recorded known one, and a
    recorded unit of another quantity, are :class:`~drill_twin.errors.ConfigError`; a
    recorded unit calibrate does not know needs the flag (then a ``warning:`` line).
    """
    from ..errors import ConfigError

    names = ", ".join(UNITS[quantity])
    if recorded is None or not recorded.strip():
        return (given or _SI[quantity]), ""
    canon = canonical_unit(recorded)
    if canon is None:
        if given is None:
            raise ConfigError(f"the log records {topic} in {recorded!r}, a unit calibrate does not know for the "
                              f"{quantity}; give {flag} ({names})")
        return given, (f"warning: the log records {topic} in {recorded!r}, which calibrate does not know; read in "
                       f"{given} as {flag} says")
    if canon not in UNITS[quantity]:
        raise ConfigError(f"the log records {topic} in {canon}, which is not a {quantity} unit ({names}): is it "
                          f"the right topic?")
    if given is not None and given != canon:
        raise ConfigError(f"{flag} {given} contradicts the log, which records {topic} in {canon}; leave {flag} out "
                          f"to use the log's unit (or fix the unit in the file and import it again)")
    return canon, ("" if given is not None else f"{quantity} {topic} in {canon} (the unit the log records)")
