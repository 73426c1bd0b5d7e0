"""DLIS (RP66 v1) time frames (dlisio) as a :class:`~drill_twin.io.fieldlog.FieldLog`. No rclpy here.

A DLIS file holds logical files, each with frames; a frame's first channel is its index.
The first frame whose index is a time (unit s, ms, min ...; or index type TIME) is read;
a file with only depth frames is refused. Scalar channels become curves (an array
channel, an image or a waveform, is left out with a note); units are kept as the file
states them. dlisio's own warnings (a non-standard unit, say) are not errors.
"""

from __future__ import annotations

import logging
import os
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import BagError
from .fieldlog import Channel, FieldLog, index_time_unit

__all__ = ["read_dlis"]


def read_dlis(path: str | os.PathLike[str], time_unit: str | None = None, frame: str | None = None) -> FieldLog:
    """Read the frame named ``frame`` of a DLIS file, else its first time-indexed frame;
    ``time_unit`` (s, ms, us, ns) for an index that states no unit, and must agree with one
    it states. dlisio's warnings (odd strings, non-standard units) become one note instead
    of lines on stderr."""
    p = Path(path)
    if not p.is_file():
        raise BagError(f"no such DLIS file: {p}")
    logging.getLogger("dlisio").setLevel(logging.ERROR)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        try:
            log = _read(p, time_unit, frame)
        except BagError:
            raise
        except Exception as err:  # noqa: BLE001 - dlisio raises several types for a damaged file
            why = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise BagError(f"{p}: cannot read as DLIS: {why}") from err
    if seen:
        first = str(seen[0].message).splitlines()[0][:120] if str(seen[0].message) else seen[0].category.__name__
        log = replace(log, notes=(*log.notes, f"note: dlisio warned {len(seen)} time(s) while reading (first: "
                                              f"{first})"))
    return log


def _s(v: object) -> str:
    """A DLIS string attribute as text (dlisio hands back bytes it cannot decode)."""
    return (v.decode("latin-1") if isinstance(v, bytes) else str(v or "")).strip()


def _read(p: Path, time_unit: str | None, want: str | None) -> FieldLog:
    from dlisio import dlis

    from .units import time_unit_ns

    notes: list[str] = []
    found = []
    with dlis.load(str(p)) as files:
        for lf in files:
            for fr in lf.frames:
                if not fr.channels:
                    continue
                idx = fr.channels[0]
                unit = _s(idx.units)
                is_time = time_unit_ns(unit) is not None or str(fr.index_type or "").upper() == "TIME"
                found.append((fr.name, fr.index_type, idx.name, unit))
                if want is not None and fr.name != want:
                    continue
                if not is_time:
                    if want is not None:
                        raise BagError(f"{p}: frame {want} is indexed by {idx.name} [{unit or 'no unit'}], type "
                                       f"{fr.index_type or '-'}: bag import needs a time-indexed frame")
                    continue
                curves = fr.curves()
                ns, unit_name, note = index_time_unit(unit, time_unit, f"frame {fr.name}'s index {idx.name}", p)
                if note:
                    notes.append(note)
                t = np.asarray(curves[idx.name], dtype=np.float64)
                if not np.all(np.isfinite(t)):
                    raise BagError(f"{p}: frame {fr.name}: the index {idx.name} has non-finite values")
                t_ns = np.rint(t * ns).astype(np.int64)
                chans = []
                for ch in fr.channels[1:]:
                    col = curves[ch.name]
                    if col.ndim != 1:
                        notes.append(f"note: channel {ch.name} of frame {fr.name} is an array "
                                     f"{list(col.shape[1:])} per sample: left out")
                        continue
                    chans.append(Channel(ch.name, _s(ch.units), np.asarray(col, dtype=np.float64)))
                n_frames = sum(len(f.frames) for f in files)
                if n_frames > 1 and want is None:
                    others = ", ".join(str(f.name) for lf2 in files for f in lf2.frames if f.name != fr.name)
                    notes.append(f"note: {n_frames} frames in the file: read frame {fr.name} (index {idx.name}); "
                                 f"give --frame NAME for another ({others})")
                return FieldLog(str(p), "dlis", idx.name, unit_name, t_ns, tuple(chans),
                                np.zeros(len(t_ns), dtype=np.int64), tuple(notes))
    if not found:
        raise BagError(f"{p}: the DLIS file has no frame with channels")
    if want is not None:
        raise BagError(f"{p}: no frame {want!r}; the frames are: {', '.join(str(n) for n, *_ in found)}")
    listing = "; ".join(f"{n} (index {i} [{u or 'no unit'}], type {ty or '-'})" for n, ty, i, u in found)
    raise BagError(f"{p}: no time-indexed frame (bag import needs time series); the frames are: {listing}")
