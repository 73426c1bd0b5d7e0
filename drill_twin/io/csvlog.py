"""Numeric topics <-> wide CSV (one time column, one column per topic). No rclpy here.

Field logs often come as spreadsheets; engineers want bags as spreadsheets too.

* :func:`export_csv`: the numeric topics of a bag as CSV. The first column is ``t_ns``
  (int log time [ns]), then one column per topic. There is one row per distinct time (more
  where a topic has several messages at one time: the k-th on the k-th row, none dropped),
  and a cell stays empty where a topic has no sample at that time. Values are as logged (no
  unit conversion), written with ``repr`` precision, so a round trip is exact. A bag that
  records units (a field-log import) gets a units row (``ns``, then each topic's unit),
  which the import reads back.
* :func:`read_csv_log` (and :func:`drill_twin.io.fieldimport.import_csv`): the inverse, and CSVs as surface systems
  export them. A time column (numbers in ``--time-unit`` s, ms, us or ns, by default the
  units row's or the header's ``Time [ms]``, or ISO-8601 date-times), a units row (detected or ``units_row``), any delimiter and ``,`` as the
  decimal mark; each other column becomes a Float64 topic of a rosbag2 MCAP bag through
  :func:`drill_twin.io.fieldimport.import_log` (nulls and empty cells dropped and counted,
  units recorded, time going backwards refused). A cell that is not a number is an error
  naming its line and column.
  Column names that are not ROS topic names (DAQ headers such as ``Bit Speed [rpm]``) are
  sanitised (:func:`sanitise_topic`: ``bit_speed_rpm``), or renamed with ``rename``
  (``{'Bit Speed [rpm]': 'dmm/bit_speed'}``); a name that appears twice, before or after
  that, is an error. The mapping and a check of the time axis's rate (a time unit slip:
  ms read as s makes a 1 kHz log 1 Hz) are reported in ``report``.
"""

from __future__ import annotations

import csv
import math
import os
import re
from decimal import Decimal
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import BagError
from .bags import read_float_series

if TYPE_CHECKING:
    from .fieldlog import FieldLog

__all__ = ["export_csv", "read_csv_log", "sanitise_topic", "column_topics", "TIME_UNITS_NS"]

TIME_UNITS_NS = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}
_TOPIC = re.compile(r"^/?[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$")


def export_csv(bag: str | os.PathLike[str], out: str | os.PathLike[str], topics: Sequence[str] | None = None) -> int:
    """Write the bag's numeric topics (or ``topics``) to ``out`` as wide CSV; returns the row count."""
    out = Path(out)
    if out.exists():
        raise BagError(f"{out} exists already; not overwriting")
    from .units import topic_units

    series = read_float_series(bag, topics)
    names = list(series)
    units = topic_units(bag)
    # one row per distinct time, and as many rows as a topic has messages at one time (a topic
    # faster than /clock): its k-th message at that time goes on the k-th row, none is dropped
    uniq = np.unique(np.concatenate([s.t_ns for s in series.values()]))
    reps = np.ones(len(uniq), dtype=np.int64)
    for s in series.values():
        u, c = np.unique(s.t_ns, return_counts=True)
        at = np.searchsorted(uniq, u)
        reps[at] = np.maximum(reps[at], c)
    row0 = np.concatenate([[0], np.cumsum(reps)[:-1]])
    times = np.repeat(uniq, reps)
    cols: list[list[str]] = []
    for name in names:
        s = series[name]
        col = [""] * len(times)
        order = np.argsort(s.t_ns, kind="stable")
        ts = s.t_ns[order]
        k = np.arange(len(ts)) - np.searchsorted(ts, ts, side="left")  # occurrence within equal times
        for r, v in zip(row0[np.searchsorted(uniq, ts)] + k, s.values[order]):
            col[int(r)] = repr(float(v))
        cols.append(col)
    tmp = out.with_name(out.name + ".tmp")
    try:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["t_ns", *[series[n].topic for n in names]])
            if units:  # a units row, as surface systems write it: import reads it back
                w.writerow(["ns", *[units.get("/" + series[n].topic.lstrip("/"), "") for n in names]])
            for i, t in enumerate(times):
                w.writerow([int(t), *[c[i] for c in cols]])
        os.replace(tmp, out)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise BagError(f"cannot write {out}: {err.strerror}") from err
    return len(times)


def sanitise_topic(header: str) -> str:
    """A ROS topic name for a CSV header: unchanged when it is one already, else lower case
    with every run of other characters (spaces, brackets, '/', '.') made one ``_``
    (``Bit Speed [rpm]`` -> ``bit_speed_rpm``, ``Speed (rad/s)`` -> ``speed_rad_s``), and
    ``c`` put before a leading digit; '' when nothing usable is left."""
    h = header.strip()
    if _TOPIC.match(h):
        return h
    s = re.sub(r"[^a-z0-9]+", "_", h.lower()).strip("_")
    if s and s[0].isdigit():
        s = "c" + s
    return s


def column_topics(header: Sequence[str], time_index: int, rename: Mapping[str, str] | None = None,
                  src: str = "CSV") -> list[tuple[str, str, str]]:
    """(header, topic, how) for each value column; ``how`` is 'as is', 'renamed' or
    'sanitised'. Duplicate names (in the header, or once renamed/sanitised), a rename
    whose OLD is not a column or whose NEW is not a topic name, and a header that
    sanitises to nothing are errors naming them."""
    rename = dict(rename or {})
    cols = [h for k, h in enumerate(header) if k != time_index]
    seen: dict[str, int] = {}
    for h in header:
        seen[h] = seen.get(h, 0) + 1
    dup = [h for h, c in seen.items() if c > 1]
    if dup:
        raise BagError(f"{src}: column name(s) {', '.join(map(repr, dup))} appear more than once in the header; "
                       "rename the columns in the file (each becomes one topic)")
    sanitised = {h: sanitise_topic(h) for h in cols}
    for old, new in rename.items():
        if old not in cols and old not in sanitised.values():
            raise BagError(f"{src}: --rename {old}={new}: no column {old!r}; the value columns are "
                           f"{', '.join(map(repr, cols))}")
        if not _TOPIC.match(new):
            raise BagError(f"{src}: --rename {old}={new}: {new!r} is not a valid ROS topic name "
                           "(letters, digits, '_', '/'-separated, starting with a letter)")
    out: list[tuple[str, str, str]] = []
    for h in cols:
        new = rename.get(h, rename.get(sanitised[h]))
        if new is not None:
            out.append((h, new, "renamed"))
        elif sanitised[h] == h:
            out.append((h, h, "as is"))
        elif sanitised[h]:
            out.append((h, sanitised[h], "sanitised"))
        else:
            raise BagError(f"{src}: column name {h!r} gives no ROS topic name; give it one with --rename '{h}=NAME'")
    topics: dict[str, str] = {}
    for h, t, _how in out:
        key = t.lstrip("/")
        if key in topics:
            raise BagError(f"{src}: columns {topics[key]!r} and {h!r} both become topic {t!r}; give one another "
                           f"name with --rename '{h}=NAME'")
        topics[key] = h
    return out


_UNIT_SUFFIX = re.compile(r"^(.*?)\s*[\[(]([^\[\]()]+)[\])]\s*$")


def _header_unit(header: str) -> str:
    """The unit a header states in brackets at its end (``Bit Speed [rpm]`` -> ``rpm``), else ''."""
    m = _UNIT_SUFFIX.match(header)
    return m.group(2).strip() if m else ""


def _number(text: str, decimal: str) -> float:
    t = text.strip()
    if decimal != ".":
        if "." in t and decimal == ",":
            raise ValueError(t)  # 1.234,5 or 1.5 with --decimal ,: refuse rather than misread
        t = t.replace(decimal, ".")
    return float(t)


def _is_number(text: str, decimal: str) -> bool:
    try:
        _number(text, decimal)
    except ValueError:
        return False
    return True


def read_csv_log(src: str | os.PathLike[str], *, time_column: str | None = None, time_unit: str | None = None,
                 delimiter: str | None = None, decimal: str = ".", units_row: bool | None = None) -> FieldLog:
    """Read a wide CSV as a :class:`~drill_twin.io.fieldlog.FieldLog`.

    ``delimiter``: one character (default: ``;`` or a tab when the header has one and
    no ``,``, else ``,``; with ``decimal=','`` the default is ``;``). ``decimal``: ``.``
    or ``,``. ``units_row``: the second row holds units (None: detected when none of
    its cells is a number or a time). Times: numbers in ``time_unit`` (s, ms, us, ns;
    default the units row's, else the time column's header's ``Time [ms]``, else s; a
    ``--time-unit`` that contradicts either is an error), parsed as decimal text, so exact to the ns; or ISO-8601 date-times
    (absolute, UTC when no offset is given). Units: the units row's, else a header's
    bracketed suffix (``Bit Speed [rpm]``).
    """
    from .fieldlog import Channel, FieldLog, parse_iso8601_ns
    from .units import TIME_UNITS_NS as TU
    from .units import time_unit_ns

    src = Path(src)
    if decimal not in (".", ","):
        raise BagError(f"--decimal {decimal!r}: use . or ,")
    if delimiter is not None and (len(delimiter) != 1 or delimiter in "\r\n\"" or (delimiter == decimal)):
        raise BagError(f"--delimiter {delimiter!r}: give one character other than the decimal mark, a quote or a "
                       "newline (e.g. ';' or tab)")
    encoding_note = ""
    try:
        raw = src.read_bytes()
    except FileNotFoundError as err:
        raise BagError(f"no such CSV file: {src}") from err
    except OSError as err:
        raise BagError(f"cannot read {src} as CSV: {err}") from err
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        try:  # Windows exports (a degree sign or a micro in a header): the numbers are ASCII either way
            text = raw.decode("cp1252")
            encoding_note = (f"note: not UTF-8 (byte 0x{raw[err.start]:02x} at offset {err.start}): read as Windows-1252; "
                             "check the column names")
        except UnicodeDecodeError as err2:
            raise BagError(f"{src}: not a LAS, WITSML or DLIS file, and not text for a CSV (byte "
                           f"0x{raw[err2.start]:02x} at offset {err2.start} is neither UTF-8 nor Windows-1252)") from err
    if "\x00" in text:
        raise BagError(f"{src}: binary data (NUL bytes): not a LAS, WITSML, DLIS or CSV file")
    first = text.split("\n", 1)[0]
    if delimiter is None:
        if decimal == ",":
            delimiter = "\t" if "\t" in first and ";" not in first else ";"
        elif "," not in first and (";" in first or "\t" in first):
            delimiter = ";" if ";" in first else "\t"
        else:
            delimiter = ","
    try:
        rows = list(csv.reader(text.splitlines(), delimiter=delimiter))
    except csv.Error as err:
        raise BagError(f"cannot read {src} as CSV: {err}") from err
    if not rows or len(rows[0]) < 2:
        shown = {",": "','", ";": "';'", "\t": "tab"}.get(delimiter, repr(delimiter))
        raise BagError(f"{src}: need a header row with a time column and at least one value column, separated by "
                       f"{shown} (give --delimiter)")
    header = [h.strip() for h in rows[0]]
    ti = 0 if time_column is None else (header.index(time_column) if time_column in header else -1)
    if ti < 0:
        raise BagError(f"{src}: no time column {time_column!r}; the header is {', '.join(header)}")
    notes: list[str] = [encoding_note] if encoding_note else []
    body_start = 1
    units = [_header_unit(h) for h in header]
    if len(rows) > 1:
        second = [c.strip() for c in rows[1]]
        looks = any(second) and not any(_is_number(c, decimal) for c in second if c) and (
            ti >= len(second) or parse_iso8601_ns(second[ti]) is None)
        if units_row or (units_row is None and looks):
            units = [second[k] if k < len(second) and second[k] else units[k] for k in range(len(header))]
            body_start = 2
            notes.append(f"units row: line 2 ({', '.join(f'{h} [{u}]' for h, u in zip(header, units) if u)})")
    # the time unit: --time-unit, else a units row's, else the time column's header's ("Time [ms]")
    stated = units[ti] if body_start == 2 else ""
    from_header = not stated and time_unit_ns(_header_unit(header[ti])) is not None
    if from_header:
        stated = _header_unit(header[ti])
    if time_unit is not None and time_unit not in TU:
        raise BagError(f"unknown time unit {time_unit!r} (use {', '.join(TIME_UNITS_NS)})")
    if time_unit is not None and stated and time_unit_ns(stated) not in (None, TU[time_unit]):
        raise BagError(f"{src}: --time-unit {time_unit} contradicts the file's time unit {stated!r} (column "
                       f"{header[ti]!r}{', in its header' if from_header else ''}); leave --time-unit out to use "
                       f"the file's")
    scale = TU[time_unit] if time_unit is not None else (time_unit_ns(stated) or TU["s"])
    unit_name = next((k for k, v in TU.items() if v == scale), "s")
    ts: list[int] = []
    lines: list[int] = []
    cols: list[list[float]] = [[] for _ in header]
    iso: bool | None = None
    naive = False
    nan = math.nan
    for line, row in enumerate(rows[body_start:], start=body_start + 1):
        if not any(c.strip() for c in row):
            continue
        if len(row) > len(header):
            raise BagError(f"{src}:{line}: {len(row)} cells, the header has {len(header)}"
                           + (" (a decimal comma read as a delimiter? give --decimal , --delimiter ';')"
                              if delimiter == "," else ""))
        cell = row[ti].strip() if ti < len(row) else ""
        if iso is None:
            iso = not _is_number(cell, decimal) and parse_iso8601_ns(cell) is not None
        if iso:
            got = parse_iso8601_ns(cell)
            if got is None:
                raise BagError(f"{src}:{line}: time {cell!r} is not an ISO-8601 date-time like the rows before")
            t, has_tz = got
            naive = naive or not has_tz
        else:
            try:
                tv = _number(cell, decimal)
            except ValueError as err:
                raise BagError(f"{src}:{line}: time {cell!r} is not a number"
                               + (" (a units row? give --units-row)" if line == 2 else "")) from err
            if not math.isfinite(tv):
                raise BagError(f"{src}:{line}: time {cell!r} is not finite")
            # exactly, as decimal text (epoch times with a fraction do not survive a float), to the ns
            t = round(Decimal(cell.replace(decimal, ".") if decimal != "." else cell) * scale)
            if t > _MAX_NS:
                raise BagError(f"{src}:{line}: time {cell!r} {unit_name} (+ t0) is past 2262 (bag times are int64 ns);"
                               f" check --time-unit and --t0-ns")
        ts.append(t)
        lines.append(line)
        for k, h in enumerate(header):
            if k == ti:
                continue
            c = row[k].strip() if k < len(row) else ""
            if not c:
                cols[k].append(nan)
                continue
            try:
                cols[k].append(_number(c, decimal))
            except ValueError as err:
                hint = " (decimal commas? give --decimal ,)" if decimal == "." and re.fullmatch(r"[+-]?\d+,\d+", c) \
                    else ""
                raise BagError(f"{src}:{line}: column {h!r}: {c!r} is not a number{hint}") from err
    if not iso and from_header and time_unit is None:
        notes.append(f"note: times read in {unit_name}, as the time column's header {header[ti]!r} says")
    if naive:
        notes.append("note: the ISO-8601 times give no UTC offset; taken as UTC")
    channels = tuple(Channel(h, units[k], np.asarray(cols[k], dtype=np.float64))
                     for k, h in enumerate(header) if k != ti)
    return FieldLog(str(src), "csv", header[ti], "" if iso else unit_name, np.asarray(ts, dtype=np.int64), channels,
                    np.asarray(lines, dtype=np.int64), tuple(notes))


_MAX_NS = 2**63 - 1


def _time_check(series: Mapping[str, tuple[np.ndarray, np.ndarray]], time_unit: str | None) -> list[str]:
    """The time axis's span and rate, and a warning when the rate says the unit is wrong
    (``time_unit`` None: date-times, no other unit to suggest)."""
    t = max((ts for ts, _v in series.values()), key=len)
    if t.size < 2:
        return []
    span_s = float(t[-1] - t[0]) * 1e-9
    d = np.diff(t)
    med = float(np.median(d[d > 0])) * 1e-9 if np.any(d > 0) else 0.0
    rate = 1.0 / med if med > 0 else math.inf
    if time_unit is None:
        lines = [f"time: {t.size} samples over {span_s:.6g} s ({rate:.4g} Hz)"]
        if not span_s > 0 or rate > 100e3 or rate < 5.0:
            lines.append(f"warning: {rate:.3g} Hz over {span_s:.3g} s is not a drilling sensor's rate: check the "
                         "time column")
        return lines
    lines = [f"time: {t.size} samples over {span_s:.6g} s ({rate:.4g} Hz) with --time-unit {time_unit}"]
    units = list(TIME_UNITS_NS)
    if not span_s > 0 or rate > 100e3:
        alt = [u for u in units if TIME_UNITS_NS[u] > TIME_UNITS_NS[time_unit]]
        lines.append(f"warning: {t.size} samples in {span_s:.3g} s is {rate:.3g} Hz, faster than any drilling "
                     f"sensor: is the time column in {' or '.join(alt) or 'another unit'}? (give --time-unit)")
    elif rate < 5.0:
        alt = [u for u in units if TIME_UNITS_NS[u] < TIME_UNITS_NS[time_unit]]
        if alt:
            lines.append(f"warning: {rate:.3g} Hz over {span_s:.6g} s is slow for a drilling sensor: if the time "
                         f"column is in {alt[0]}, the log is {rate * TIME_UNITS_NS[time_unit] / TIME_UNITS_NS[alt[0]]:.4g}"
                         f" Hz over {span_s * TIME_UNITS_NS[alt[0]] / TIME_UNITS_NS[time_unit]:.6g} s "
                         f"(give --time-unit {alt[0]})")
    return lines
