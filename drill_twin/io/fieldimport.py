"""Field logs (LAS 2.0, WITSML 1.4.1.1, DLIS, CSV) into bags: one import for every format.

:func:`import_log` picks the reader by the file's content (:func:`sniff_format`), which
returns a :class:`~drill_twin.io.fieldlog.FieldLog`; it drops and counts nulls (the file's
own null value, ``-999.25`` and ``-9999`` unless told otherwise, empty cells), refuses a
time that goes backwards (naming the first row), maps mnemonics to topics
(:func:`~drill_twin.io.csvlog.column_topics`: ``--rename``, else sanitised) and writes a
rosbag2 MCAP bag of Float64 topics that records each topic's unit. The readers import only
:mod:`.fieldlog`, never this module. No rclpy here.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import BagError
from .fieldlog import MAX_NS, NO_UNIT, FieldLog

__all__ = ["FORMATS", "DEFAULT_NULLS", "sniff_format", "read_field_log", "import_log", "import_csv"]

#: Values taken as "no sample" unless ``nulls`` says otherwise (LAS's customary NULL, and -9999).
DEFAULT_NULLS: tuple[float, ...] = (-999.25, -9999.0)
#: The formats :func:`import_log` reads.
FORMATS = ("las", "witsml", "dlis", "csv")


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
            if ch.unit and ch.unit.strip().lower() not in NO_UNIT:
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


def import_csv(src: str | os.PathLike[str], out: str | os.PathLike[str], *, time_column: str | None = None,
               time_unit: str | None = None, t0_ns: int = 0, storage: str = "mcap",
               rename: Mapping[str, str] | None = None, report: list[str] | None = None,
               delimiter: str | None = None, decimal: str = ".", units_row: bool | None = None,
               nulls: Sequence[float] | None = None) -> Path:
    """Make a rosbag2 bag of Float64 topics from a wide CSV; returns the bag directory.

    :func:`read_csv_log` reads it (``time_column``, ``time_unit``, ``delimiter``,
    ``decimal``, ``units_row``), then :func:`import_log` writes it:
    ``t0_ns`` is added to every time [ns]; other columns become topics named by their
    headers (:func:`column_topics`: renamed by ``rename``, else sanitised); ``nulls`` and
    empty cells are dropped and counted; the units found are recorded with the topics.
    Lines for the user (the column -> topic mapping, ``warning:`` lines on the time axis)
    are appended to ``report``.
    """
    return import_log(src, out, fmt="csv", rename=rename, nulls=nulls, t0_ns=t0_ns, storage=storage, report=report,
                      time_column=time_column, time_unit=time_unit, delimiter=delimiter, decimal=decimal,
                      units_row=units_row)
