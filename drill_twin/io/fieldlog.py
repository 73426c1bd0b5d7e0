"""The one table shape of a field log (LAS 2.0, WITSML 1.4.1.1, DLIS, CSV), as every reader returns it.

Each format's reader (:mod:`.las`, :mod:`.witsml`, :mod:`.dlis`, :mod:`.csvlog`) returns a
:class:`FieldLog`: a time index in int nanoseconds, and channels (mnemonic, the unit the
file states, float values with NaN where a cell is empty). :mod:`.fieldimport` picks the
reader and writes the bag. No rclpy here; this module imports no reader.
"""

from __future__ import annotations

import calendar
import re
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import BagError

__all__ = ["Channel", "FieldLog", "parse_iso8601_ns", "index_time_unit", "MAX_NS", "NO_UNIT"]

MAX_NS = 2**63 - 1
NO_UNIT = {"unitless", "none", "-", "n/a", "na", "dimensionless"}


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
