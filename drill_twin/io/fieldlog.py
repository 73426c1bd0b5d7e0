"""Field logs (LAS 2.0, WITSML 1.4.1.1, DLIS, CSV) into bags: one table shape, one import.

Each format's reader (:mod:`.las`, :mod:`.witsml`, :mod:`.dlis`, :mod:`.csvlog`) returns a
:class:`FieldLog`: a time index in int nanoseconds, and channels (mnemonic, the unit the
file states, float values with NaN where a cell is empty). :func:`import_log` picks the
reader by the file's content (:func:`sniff_format`), drops and counts nulls (the file's
own null value, ``-999.25`` and ``-9999`` unless told otherwise, empty cells), refuses a
time that goes backwards (naming the first row), maps mnemonics to topics
(:func:`~drill_twin.io.csvlog.column_topics`: ``--rename``, else sanitised) and writes a
rosbag2 MCAP bag of Float64 topics that records each topic's unit. No rclpy here.
"""

from __future__ import annotations

import calendar
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import BagError

__all__ = ["Channel", "FieldLog", "FORMATS", "DEFAULT_NULLS", "sniff_format", "read_field_log", "import_log",
           "parse_iso8601_ns", "index_time_unit", "MAX_NS"]

#: Values taken as "no sample" unless ``nulls`` says otherwise (LAS's customary NULL, and -9999).
DEFAULT_NULLS: tuple[float, ...] = (-999.25, -9999.0)
#: The formats :func:`import_log` reads.
FORMATS = ("las", "witsml", "dlis", "csv")
MAX_NS = 2**63 - 1
_NO_UNIT = {"unitless", "none", "-", "n/a", "na", "dimensionless"}


@dataclass(frozen=True)
class Channel:
    """One logged curve: its mnemonic, the unit the file states ('' if none) and its values
    (one per index row, NaN where the cell is empty); ``nulls`` are the file's own null values."""

    name: str
    unit: str
    values: NDArray[np.float64]
    nulls: tuple[float, ...] = ()


@dataclass(frozen=True)
class FieldLog:
    """A time-indexed log as read: ``t_ns`` [ns] per row (absolute or relative, as the file
    has it), the index's mnemonic and unit, the channels, and the file line of each row
    (``row_lines``; 0 where the format has no lines) for messages."""

    source: str
    format: str
    index_name: str
    index_unit: str
    t_ns: NDArray[np.int64]
    channels: tuple[Channel, ...]
    row_lines: NDArray[np.int64]
    notes: tuple[str, ...] = field(default=())

    def row(self, i: int) -> str:
        """How a message names row ``i`` (0-based): its line in the file, else its data row."""
        line = int(self.row_lines[i]) if i < len(self.row_lines) else 0
        return f"line {line}" if line > 0 else f"data row {i + 1}"


def sniff_format(path: str | os.PathLike[str]) -> str:
    """``las``, ``witsml``, ``dlis`` or ``csv``, by the file's first bytes (not its name).

    DLIS: a storage unit label (``V1.00RECORD`` at byte 4); LAS: the first line that is
    not blank or a ``#`` comment starts with ``~V``; WITSML: XML whose first element is
    ``logs`` or ``log``; anything else is read as CSV.
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            head = fh.read(8192)
    except FileNotFoundError as err:
        raise BagError(f"no such file: {p}") from err
    except IsADirectoryError as err:
        raise BagError(f"{p} is a directory, not a log file (bag import reads LAS, WITSML, DLIS or CSV)") from err
    except OSError as err:
        raise BagError(f"cannot read {p}: {err.strerror}") from err
    if head[4:15] == b"V1.00RECORD":
        return "dlis"
    text = head.decode("utf-8", errors="replace").lstrip("\ufeff")
    for line in text.splitlines():
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        if s[:2].upper() == "~V":
            return "las"
        break
    if text.lstrip().startswith("<"):
        body = re.sub(r"<\?.*?\?>|<!--.*?-->", "", text, flags=re.S).lstrip()
        if re.match(r"<([A-Za-z_][\w.-]*:)?logs?[\s>/]", body):
            return "witsml"
    return "csv"


def read_field_log(path: str | os.PathLike[str], fmt: str = "auto", **csv_options: object) -> FieldLog:
    """Read ``path`` with the reader of ``fmt`` (``auto``: :func:`sniff_format`); ``csv_options``
    are the CSV reader's, besides ``time_unit`` (every format), ``log`` (WITSML: the log's name
    or uid) and ``frame`` (DLIS: the frame's name)."""
    kind = sniff_format(path) if fmt == "auto" else fmt
    if kind not in FORMATS:
        raise BagError(f"unknown log format {fmt!r} (use auto, {', '.join(FORMATS)})")
    if kind == "las":
        from .las import read_las

        return read_las(path, time_unit=csv_options.get("time_unit"))  # type: ignore[arg-type]
    if kind == "witsml":
        from .witsml import read_witsml

        return read_witsml(path, time_unit=csv_options.get("time_unit"),  # type: ignore[arg-type]
                           log_name=csv_options.get("log"))  # type: ignore[arg-type]
    if kind == "dlis":
        from .dlis import read_dlis

        return read_dlis(path, time_unit=csv_options.get("time_unit"),  # type: ignore[arg-type]
                         frame=csv_options.get("frame"))  # type: ignore[arg-type]
    from .csvlog import read_csv_log

    return read_csv_log(path, **{k: v for k, v in csv_options.items() if k not in ("log", "frame")})  # type: ignore


_ISO = re.compile(r"^(\d{4})-(\d{2})-(\d{2})(?:[T ](\d{2}):(\d{2})(?::(\d{2})(?:[.,](\d+))?)?)?"
                  r"\s*(Z|[+-]\d{2}(?::?\d{2})?)?$")


def parse_iso8601_ns(text: str) -> tuple[int, bool] | None:
    """(ns since the Unix epoch, whether the text gave a UTC offset) of an ISO-8601 date-time
    (``2026-12-17T12:00:00.123456789Z``, ``2026-12-17 12:00:00,5+01:00``); exact to the ns.
    None when ``text`` is not one. A time without an offset is read as UTC."""
    m = _ISO.match(text.strip())
    if not m:
        return None
    y, mo, d, h, mi, s, frac, tz = m.groups()
    try:
        secs = calendar.timegm((int(y), int(mo), int(d), int(h or 0), int(mi or 0), int(s or 0), 0, 0, 0))
    except (ValueError, OverflowError):
        return None
    if not (1 <= int(mo) <= 12 and 1 <= int(d) <= 31 and int(h or 0) < 24 and int(mi or 0) < 60 and int(s or 0) < 61):
        return None
    ns = secs * 1_000_000_000 + (int((frac or "0")[:9].ljust(9, "0")) if frac else 0)
    if tz and tz != "Z":
        sign = -1 if tz[0] == "-" else 1
        digits = tz[1:].replace(":", "")
        off_min = int(digits[:2]) * 60 + (int(digits[2:4]) if len(digits) > 2 else 0)
        ns -= sign * off_min * 60_000_000_000
    return ns, tz is not None


def index_time_unit(stated: str, given: str | None, what: str, src: object) -> tuple[int, str, str]:
    """(ns per unit, the unit's name, a note or '') of a numeric time index whose file states
    ``stated`` ('' when none) and for which the CLI gave ``given`` (``--time-unit``; None when
    left out). A flag that contradicts the file is an error; with neither, seconds and a note.
    ``what`` names the index in messages (``the index curve TIME``)."""
    from .units import TIME_UNITS_NS, time_unit_ns

    ns = time_unit_ns(stated) if stated else None
    if given is not None:
        if given not in TIME_UNITS_NS:
            raise BagError(f"unknown time unit {given!r} (use s, ms, us or ns)")
        if ns is not None and ns != TIME_UNITS_NS[given]:
            raise BagError(f"{src}: --time-unit {given} contradicts {what} [{stated}]; leave --time-unit out to use "
                           "the file's")
        ns = TIME_UNITS_NS[given]
    note = ""
    if ns is None:
        ns, note = TIME_UNITS_NS["s"], f"note: {what} states no unit: read in s (give --time-unit)"
    return ns, next(k for k, v in TIME_UNITS_NS.items() if v == ns), note


def _null_mask(values: NDArray[np.float64], nulls: Sequence[float]) -> NDArray[np.bool_]:
    mask = ~np.isfinite(values)
    for v in nulls:
        mask |= values == v
    return mask


def import_log(src: str | os.PathLike[str], out: str | os.PathLike[str], *, fmt: str = "auto",
               rename: Mapping[str, str] | None = None, nulls: Sequence[float] | None = None, t0_ns: int = 0,
               storage: str = "mcap", report: list[str] | None = None, **csv_options: object) -> Path:
    """Make a rosbag2 bag of Float64 topics from a field log; returns the bag directory.

    ``fmt``: ``auto`` (by content), ``las``, ``witsml``, ``dlis`` or ``csv``;
    ``csv_options`` go to the reader (``time_column``, ``time_unit``, ``delimiter``,
    ``decimal``, ``units_row``; ``time_unit`` also for a LAS/WITSML/DLIS index that states
    none). ``nulls``: values that mean "no sample" (default :data:`DEFAULT_NULLS`; the
    file's own null value and empty cells always count), each dropped and counted.
    ``t0_ns`` is added to every time [ns]. Lines for the user (the format, the mapping,
    the dropped nulls, the units, ``warning:`` lines on the time axis) go to ``report``.
    A time that goes backwards is an error naming the first row where it does.
    """
    from .bagwrite import write_float_bag
    from .csvlog import TIME_UNITS_NS as CSV_TIME_UNITS
    from .csvlog import _time_check, column_topics
    from .units import canonical_unit, units_custom_data

    log = read_field_log(src, fmt, **csv_options)
    lines: list[str] = [f"format: {log.format} ({len(log.t_ns)} rows, index {log.index_name}"
                        + (f" [{log.index_unit}]" if log.index_unit and f"[{log.index_unit}]" not in log.index_name
                           else "") + ")"]
    lines.extend(log.notes)
    if len(log.t_ns) == 0 or not log.channels:
        raise BagError(f"{src}: no samples (only a header?)")
    t = log.t_ns
    if len(t) > 1:
        back = np.flatnonzero(np.diff(t) < 0)
        if back.size:
            i = int(back[0]) + 1
            raise BagError(f"{src}: {log.row(i)}: time {log.index_name} goes backwards ({int(t[i]) * 1e-9:.10g} s "
                           f"after {int(t[i - 1]) * 1e-9:.10g} s at the row before; {back.size} such step(s)): sort "
                           f"the log by time or cut it before the jump")
    lo, hi = int(t[0]) + int(t0_ns), int(t[-1]) + int(t0_ns)  # t is monotonic here
    if hi > MAX_NS:
        raise BagError(f"{src}: time + --t0-ns {t0_ns} is past 2262 (bag times are int64 ns); check --t0-ns "
                       "and the time unit")
    if lo < 0:
        raise BagError(f"{src}: {log.row(0)}: time {lo} ns is before 0 (give --t0-ns)")
    if t0_ns:
        t = t + np.int64(t0_ns)
    header = [log.index_name, *[c.name for c in log.channels]]
    mapping = column_topics(header, 0, rename, str(src))
    null_set = tuple(DEFAULT_NULLS if nulls is None else nulls)
    series: dict[str, tuple[NDArray[np.int64], NDArray[np.float64]]] = {}
    units: dict[str, str] = {}
    dropped: list[str] = []
    for (h, topic, how), ch in zip(mapping, log.channels):
        if how != "as is":
            lines.append(f"column {h!r} -> topic {topic} ({how})")
        bad = _null_mask(ch.values, (*null_set, *ch.nulls))
        n_bad = int(bad.sum())
        if n_bad:
            stated = [v for v in (*ch.nulls, *null_set) if np.any(ch.values == v)]
            what = ", ".join(f"{v:g}" for v in dict.fromkeys(stated))
            n_empty = int((~np.isfinite(ch.values)).sum())
            parts = ([f"{n_bad - n_empty} null ({what})"] if n_bad - n_empty else []) + (
                [f"{n_empty} empty"] if n_empty else [])
            dropped.append(f"{h} {n_bad} ({' + '.join(parts)})")
        keep = ~bad
        if keep.any():
            series[topic] = (t[keep], ch.values[keep])
            if ch.unit and ch.unit.strip().lower() not in _NO_UNIT:
                units[topic] = canonical_unit(ch.unit) or ch.unit
        else:
            lines.append(f"warning: column {h!r} has no sample (every cell null or empty); no topic {topic}")
    if dropped:
        lines.append(f"dropped null/empty cells: {'; '.join(dropped)}")
    if not series:
        raise BagError(f"{src}: no samples (every value cell is null or empty)")
    if units:
        lines.append("units: " + ", ".join(f"{k} [{v}]" for k, v in units.items())
                     + " (recorded in the bag; calibrate uses them)")
    unknown = sorted({v for v in units.values() if canonical_unit(v) is None})
    if unknown:
        lines.append(f"note: unit(s) {', '.join(map(repr, unknown))} are recorded as written; calibrate knows "
                     f"rad/s, rpm, N.m, kN.m, ft.lbf, kft.lbf, N, kN, lbf, klbf")
    # --time-unit hints only where that flag decides the unit (a CSV); a LAS/WITSML/DLIS index states its own
    lines.extend(_time_check(series, log.index_unit if log.format == "csv" and log.index_unit in CSV_TIME_UNITS
                             else None))
    if report is not None:
        report.extend(lines)
    custom = units_custom_data(units)
    custom["source"] = f"{Path(src).name} ({log.format})"
    return write_float_bag(out, series, storage=storage, custom_data=custom)
