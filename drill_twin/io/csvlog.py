"""Numeric topics <-> wide CSV (one time column, one column per topic). No rclpy here.

Field logs often come as spreadsheets; engineers want bags as spreadsheets too.

* :func:`export_csv`: the numeric topics of a bag as CSV. The first column is ``t_ns``
  (int log time [ns]), then one column per topic. There is one row per distinct time (more
  where a topic has several messages at one time: the k-th on the k-th row, none dropped),
  and a cell stays empty where a topic has no sample at that time. Values are as logged (no
  unit conversion), written with ``repr`` precision, so a round trip is exact.
* :func:`import_csv`: the inverse. It reads a time column (``--time-unit`` s, ms, us or ns)
  and makes each other column a Float64 topic of a rosbag2 MCAP bag. Empty cells are
  skipped, and any other cell that is not a number is an error naming its line and column.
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
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..errors import BagError
from .bags import read_float_series
from .bagwrite import write_float_bag

__all__ = ["export_csv", "import_csv", "sanitise_topic", "column_topics", "TIME_UNITS_NS"]

TIME_UNITS_NS = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}
_TOPIC = re.compile(r"^/?[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$")


def export_csv(bag: str | os.PathLike[str], out: str | os.PathLike[str], topics: Sequence[str] | None = None) -> int:
    """Write the bag's numeric topics (or ``topics``) to ``out`` as wide CSV; returns the row count."""
    out = Path(out)
    if out.exists():
        raise BagError(f"{out} exists already; not overwriting")
    series = read_float_series(bag, topics)
    names = list(series)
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


def import_csv(src: str | os.PathLike[str], out: str | os.PathLike[str], *, time_column: str | None = None,
               time_unit: str = "s", t0_ns: int = 0, storage: str = "mcap",
               rename: Mapping[str, str] | None = None, report: list[str] | None = None) -> Path:
    """Make a rosbag2 bag of Float64 topics from a wide CSV; returns the bag directory.

    ``time_column``: its header name (default: the first column); ``time_unit``: s, ms, us
    or ns. ``t0_ns`` is added to every time [ns]. That helps when the log's time is
    relative and a wall-clock start is wanted. Other columns become topics named by
    their headers (:func:`column_topics`: renamed by ``rename``, else sanitised). Lines
    for the user (the column -> topic mapping, ``warning:`` lines on the time axis) are
    appended to ``report``.
    """
    src = Path(src)
    if time_unit not in TIME_UNITS_NS:
        raise BagError(f"unknown time unit {time_unit!r} (use {', '.join(TIME_UNITS_NS)})")
    try:
        with open(src, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError as err:
        raise BagError(f"no such CSV file: {src}") from err
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise BagError(f"cannot read {src} as CSV: {err}") from err
    if not rows or len(rows[0]) < 2:
        raise BagError(f"{src}: need a header row with a time column and at least one value column")
    header = [h.strip() for h in rows[0]]
    ti = 0 if time_column is None else (header.index(time_column) if time_column in header else -1)
    if ti < 0:
        raise BagError(f"{src}: no time column {time_column!r}; the header is {', '.join(header)}")
    mapping = column_topics(header, ti, rename, str(src))
    topic_of = {h: t for h, t, _how in mapping}
    if report is not None:
        for h, t, how in mapping:
            if how != "as is":
                report.append(f"column {h!r} -> topic {t} ({how})")
    scale = TIME_UNITS_NS[time_unit]
    data: dict[str, tuple[list[int], list[float]]] = {h: ([], []) for k, h in enumerate(header) if k != ti}
    for line, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        if len(row) > len(header):
            raise BagError(f"{src}:{line}: {len(row)} cells, the header has {len(header)}")
        try:
            tv = float(row[ti])
        except (ValueError, IndexError) as err:
            raise BagError(f"{src}:{line}: time {row[ti] if ti < len(row) else ''!r} is not a number") from err
        if not math.isfinite(tv):
            raise BagError(f"{src}:{line}: time {row[ti]!r} is not finite")
        text = row[ti].strip()
        # integers exactly (ns times do not survive a float), decimals rounded to the ns
        t = t0_ns + (int(text) * scale if re.fullmatch(r"[+-]?\d+", text) else round(tv * scale))
        if t < 0:
            raise BagError(f"{src}:{line}: time {row[ti]!r} {time_unit} is before 0 (give --t0-ns)")
        if t > _MAX_NS:
            raise BagError(f"{src}:{line}: time {row[ti]!r} {time_unit} (+ t0) is past 2262 (bag times are int64 ns); "
                           f"check --time-unit and --t0-ns")
        for k, h in enumerate(header):
            if k == ti or k >= len(row) or not row[k].strip():
                continue
            try:
                v = float(row[k])
            except ValueError as err:
                raise BagError(f"{src}:{line}: column {h!r}: {row[k]!r} is not a number") from err
            data[h][0].append(t)
            data[h][1].append(v)
    series = {topic_of[h]: (np.asarray(ts, dtype=np.int64), np.asarray(vs)) for h, (ts, vs) in data.items() if ts}
    if not series:
        raise BagError(f"{src}: no samples (only a header?)")
    if report is not None:
        report.extend(_time_check(series, time_unit))
    return write_float_bag(out, series, storage=storage)


_MAX_NS = 2**63 - 1


def _time_check(series: Mapping[str, tuple[np.ndarray, np.ndarray]], time_unit: str) -> list[str]:
    """The time axis's span and rate, and a warning when the rate says the unit is wrong."""
    t = max((ts for ts, _v in series.values()), key=len)
    if t.size < 2:
        return []
    span_s = float(t[-1] - t[0]) * 1e-9
    d = np.diff(t)
    med = float(np.median(d[d > 0])) * 1e-9 if np.any(d > 0) else 0.0
    rate = 1.0 / med if med > 0 else math.inf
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
