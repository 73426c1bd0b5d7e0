"""LAS 2.0 time logs (lasio) as a :class:`~drill_twin.io.fieldlog.FieldLog`. No rclpy here.

The index is the first curve; it must be a time (unit s, ms, min ...; a depth-indexed
log is refused, since the twin needs time series). The header's ``NULL`` is kept with
each curve so that :func:`~drill_twin.io.fieldimport.import_log` drops and counts it; the
curve units are kept as the file states them.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from ..errors import BagError
from .fieldlog import Channel, FieldLog, index_time_unit

__all__ = ["read_las"]

_DEPTH_UNITS = {"m", "ft", "f", "0.1in", ".1in", "in", "cm", "mm"}


def _numbers(p: Path, mnemonic: str, data: object) -> np.ndarray:
    """A curve as float64; a cell that is not a number is an error naming its data row."""
    try:
        return np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError):
        cells = list(np.asarray(data, dtype=object))
        for i, c in enumerate(cells):
            try:
                float(c)
            except (TypeError, ValueError):
                raise BagError(f"{p}: data row {i + 1}: curve {mnemonic}: {str(c)!r} is not a number") from None
        raise BagError(f"{p}: curve {mnemonic} is not numeric") from None


def read_las(path: str | os.PathLike[str], time_unit: str | None = None) -> FieldLog:
    """Read a LAS 2.0 file whose index is time; ``time_unit`` (s, ms, us, ns) for an index
    that states no unit, and must agree with one it states."""
    import lasio

    from .units import time_unit_ns

    p = Path(path)
    logging.getLogger("lasio").setLevel(logging.ERROR)  # its "engine" chatter is not the user's business
    try:
        las = lasio.read(str(p), null_policy="none", ignore_header_errors=False)
    except FileNotFoundError as err:
        raise BagError(f"no such LAS file: {p}") from err
    except Exception as err:  # noqa: BLE001 - lasio raises many types for a bad file
        raise BagError(f"{p}: cannot read as LAS 2.0: {str(err).splitlines()[0] if str(err) else type(err).__name__}"
                       ) from err
    curves = list(las.curves)
    if len(curves) < 2:
        raise BagError(f"{p}: a LAS log needs an index curve and at least one data curve, found {len(curves)} curve(s)")
    idx = curves[0]
    unit = (idx.unit or "").strip()
    ns = time_unit_ns(unit) if unit else None
    if ns is None and unit:
        kind = "depth" if unit.lower() in _DEPTH_UNITS or idx.mnemonic.upper().startswith("DEP") else "not time"
        raise BagError(f"{p}: the index curve {idx.mnemonic} is in {unit!r} ({kind}): bag import needs a "
                       f"time-indexed log (index unit s, ms, min ...)")
    ns, unit_name, note = index_time_unit(unit, time_unit, f"the index curve {idx.mnemonic}", p)
    notes = [note] if note else []
    null = las.well["NULL"].value if "NULL" in las.well else None
    try:
        nulls = (float(null),) if null not in (None, "") else ()
    except (TypeError, ValueError):
        nulls = ()
    t_raw = _numbers(p, idx.mnemonic, idx.data)
    bad = ~np.isfinite(t_raw) | np.isin(t_raw, nulls)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise BagError(f"{p}: data row {i + 1}: the index {idx.mnemonic} is null or not a number; a time log needs "
                       "a time on every row")
    t_ns = np.rint(t_raw * ns).astype(np.int64)
    channels = tuple(Channel(c.mnemonic, (c.unit or "").strip(), _numbers(p, c.mnemonic, c.data), nulls)
                     for c in curves[1:])
    if any(c.mnemonic.endswith(":1") for c in curves):
        notes.append("note: duplicate curve mnemonics were numbered by lasio (NAME:1, NAME:2)")
    return FieldLog(str(p), "las", idx.mnemonic, unit_name, t_ns, channels,
                    np.zeros(len(t_ns), dtype=np.int64), tuple(notes))
