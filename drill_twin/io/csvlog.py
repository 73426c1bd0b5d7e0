"""Numeric topics <-> wide CSV (one time column, one column per topic). No rclpy here.

Field logs often come as spreadsheets; engineers want bags as spreadsheets too.

* :func:`export_csv`: the numeric topics of a bag as CSV. The first column is ``t_ns``
  (int log time [ns]), then one column per topic. There is one row per distinct time, and
  a cell stays empty where a topic has no sample at that time. Values are as logged (no
  unit conversion), written with ``repr`` precision, so a round trip is exact.
* :func:`import_csv`: the inverse. It reads a time column (``--time-unit`` s, ms, us or ns)
  and makes each other column a Float64 topic of a rosbag2 MCAP bag. Empty cells are
  skipped, and any other cell that is not a number is an error naming its line and column.
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import BagError
from .bags import read_float_series
from .bagwrite import write_float_bag

__all__ = ["export_csv", "import_csv", "TIME_UNITS_NS"]

TIME_UNITS_NS = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}
_TOPIC = re.compile(r"^/?[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$")


def export_csv(bag: str | os.PathLike[str], out: str | os.PathLike[str], topics: Sequence[str] | None = None) -> int:
    """Write the bag's numeric topics (or ``topics``) to ``out`` as wide CSV; returns the row count."""
    out = Path(out)
    if out.exists():
        raise BagError(f"{out} exists already; not overwriting")
    series = read_float_series(bag, topics)
    names = list(series)
    times = np.unique(np.concatenate([s.t_ns for s in series.values()]))
    cols: list[list[str]] = []
    for name in names:
        s = series[name]
        col = [""] * len(times)
        for t, v in zip(np.searchsorted(times, s.t_ns), s.values):
            col[int(t)] = repr(float(v))  # a later duplicate time overwrites: one cell per time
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


def import_csv(src: str | os.PathLike[str], out: str | os.PathLike[str], *, time_column: str | None = None,
               time_unit: str = "s", t0_ns: int = 0, storage: str = "mcap") -> Path:
    """Make a rosbag2 bag of Float64 topics from a wide CSV; returns the bag directory.

    ``time_column``: its header name (default: the first column); ``time_unit``: s, ms, us
    or ns. ``t0_ns`` is added to every time [ns]. That helps when the log's time is
    relative and a wall-clock start is wanted. Other columns become topics named by
    their headers.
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
    bad = [h for k, h in enumerate(header) if k != ti and not _TOPIC.match(h)]
    if bad:
        raise BagError(f"{src}: column names {', '.join(map(repr, bad))} are not valid ROS topic names")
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
        for k, h in enumerate(header):
            if k == ti or k >= len(row) or not row[k].strip():
                continue
            try:
                v = float(row[k])
            except ValueError as err:
                raise BagError(f"{src}:{line}: column {h!r}: {row[k]!r} is not a number") from err
            data[h][0].append(t)
            data[h][1].append(v)
    series = {h: (np.asarray(ts, dtype=np.int64), np.asarray(vs)) for h, (ts, vs) in data.items() if ts}
    if not series:
        raise BagError(f"{src}: no samples (only a header?)")
    return write_float_bag(out, series, storage=storage)
