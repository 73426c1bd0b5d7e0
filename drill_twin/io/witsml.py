"""WITSML 1.4.1.1 time logs (standard-library XML) as a :class:`~drill_twin.io.fieldlog.FieldLog`.

A ``<logs>`` document's ``<log>``: ``indexType`` ``date time`` (ISO-8601 index) or
``elapsed time`` (a number in the index curve's unit); ``indexCurve`` names the index;
``logCurveInfo`` gives each curve's mnemonic, unit and ``nullValue`` (the log's own
``nullValue`` otherwise); ``logData`` holds ``mnemonicList``, ``unitList`` and one
comma-separated ``data`` row per index. Namespaces are matched by local name, so 1.3.1
documents read too where they carry the same elements. No rclpy here.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import BagError
from .fieldlog import Channel, FieldLog, index_time_unit, parse_iso8601_ns

__all__ = ["read_witsml"]

#: The largest WITSML file read (bytes); the standard's servers page logs far below this.
MAX_BYTES = 512 * 1024**2


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _child(el: ET.Element, name: str) -> ET.Element | None:
    return next((c for c in el if _local(c.tag) == name), None)


def _children(el: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in el if _local(c.tag) == name]


def _text(el: ET.Element | None) -> str:
    return (el.text or "").strip() if el is not None else ""


def _float_or_none(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def read_witsml(path: str | os.PathLike[str], time_unit: str | None = None, log_name: str | None = None) -> FieldLog:
    """Read a ``<log>`` of a WITSML 1.4.1.1 ``<logs>`` document (time-indexed): the one whose
    ``name`` or ``uid`` is ``log_name``, else the first; ``time_unit`` (s, ms, us, ns) for an
    ``elapsed time`` index that states no unit."""
    from .units import time_unit_ns

    p = Path(path)
    try:
        if p.stat().st_size > MAX_BYTES:
            raise BagError(f"{p}: {p.stat().st_size} bytes is more than bag import reads from one WITSML file "
                           f"({MAX_BYTES} bytes); split the log")
        root = ET.parse(p).getroot()
    except FileNotFoundError as err:
        raise BagError(f"no such WITSML file: {p}") from err
    except ET.ParseError as err:
        raise BagError(f"{p}: not well-formed XML ({err})") from err
    except OSError as err:
        raise BagError(f"cannot read {p}: {err.strerror}") from err
    logs = [root] if _local(root.tag) == "log" else _children(root, "log")
    if not logs:
        raise BagError(f"{p}: a WITSML <{_local(root.tag)}> document with no <log>")
    names = ", ".join(repr(_text(_child(lg, "name")) or lg.get("uid", "?")) for lg in logs)
    notes = []
    if log_name is not None:
        chosen = [lg for lg in logs if log_name in (_text(_child(lg, "name")), lg.get("uid"))]
        if not chosen:
            raise BagError(f"{p}: no log named {log_name!r} (name or uid); the logs are {names}")
        log = chosen[0]
    else:
        log = logs[0]
        if len(logs) > 1:
            notes.append(f"warning: {len(logs)} logs in the file ({names}): importing the first only (give --log NAME "
                         "for another)")
    index_type = _text(_child(log, "indexType")).lower()
    if index_type and index_type not in ("date time", "elapsed time"):
        raise BagError(f"{p}: the log is indexed by {index_type!r}: bag import needs a time log (indexType "
                       "'date time' or 'elapsed time')")
    log_null = _text(_child(log, "nullValue"))
    delim = _text(_child(log, "dataDelimiter")) or ","  # 1.4.1: one character, ',' by default
    infos = {}
    order: list[tuple[float, int, str]] = []
    for k, ci in enumerate(_children(log, "logCurveInfo")):
        mn = _text(_child(ci, "mnemonic"))
        if mn:
            infos[mn] = (_text(_child(ci, "unit")), _text(_child(ci, "nullValue")) or log_null,
                         _text(_child(ci, "typeLogData")).lower())
            col = _float_or_none(_text(_child(ci, "columnIndex")))  # 1.3.1 numbers the columns
            order.append((col if col is not None else float(k), k, mn))
    blocks = _children(log, "logData")
    if not blocks:
        raise BagError(f"{p}: the log has no <logData>")
    mnemonics: list[str] = []
    units: list[str] = []
    rows: list[list[str]] = []
    for b in blocks:
        ml = [m.strip() for m in _text(_child(b, "mnemonicList")).split(",")] if _child(b, "mnemonicList") is not None \
            else [mn for _c, _k, mn in sorted(order)]
        ul = [u.strip() for u in _text(_child(b, "unitList")).split(",")] if _child(b, "unitList") is not None else []
        if not mnemonics:
            mnemonics, units = ml, ul
        elif ml != mnemonics:
            raise BagError(f"{p}: the log's <logData> blocks list different mnemonics ({','.join(mnemonics)} and "
                           f"{','.join(ml)}); import them one by one")
        rows.extend([c.strip() for c in (d.text or "").split(delim)] for d in _children(b, "data"))
    if len(mnemonics) < 2 or not all(mnemonics):
        raise BagError(f"{p}: <mnemonicList> needs the index and at least one curve, got {','.join(mnemonics)!r}")
    index = _text(_child(log, "indexCurve")) or mnemonics[0]
    if index not in mnemonics:
        raise BagError(f"{p}: the index curve {index!r} is not in <mnemonicList> ({', '.join(mnemonics)})")
    ti = mnemonics.index(index)
    unit_of = [(units[k] if k < len(units) and units[k] and units[k].lower() != "unitless" else
                infos.get(m, ("", "", ""))[0]) for k, m in enumerate(mnemonics)]
    date_time = index_type == "date time" or infos.get(index, ("", "", ""))[2] == "date time" or (
        not index_type and bool(rows) and parse_iso8601_ns(rows[0][ti] if ti < len(rows[0]) else "") is not None)
    n = len(rows)
    t_ns = np.empty(n, dtype=np.int64)
    ns = 0
    unit_name = ""
    if not date_time:
        iu = unit_of[ti]
        if iu and time_unit_ns(iu) is None:
            raise BagError(f"{p}: the index {index} is in {iu!r}, not a time unit")
        ns, unit_name, note = index_time_unit(iu, time_unit, f"the index {index}", p)
        if note:
            notes.append(note)
    naive = False
    values = np.full((len(mnemonics), n), np.nan)
    for r, cells in enumerate(rows):
        if len(cells) != len(mnemonics):
            raise BagError(f"{p}: <data> row {r + 1} has {len(cells)} values, <mnemonicList> {len(mnemonics)}")
        cell = cells[ti]
        if date_time:
            got = parse_iso8601_ns(cell)
            if got is None:
                raise BagError(f"{p}: <data> row {r + 1}: index {cell!r} is not an ISO-8601 date-time")
            t_ns[r], tz = got
            naive = naive or not tz
        else:
            v = _float_or_none(cell)
            if v is None or not np.isfinite(v):
                raise BagError(f"{p}: <data> row {r + 1}: index {cell!r} is not a number")
            t_ns[r] = round(v * ns)
        for k, c in enumerate(cells):
            if k != ti and c:
                v = _float_or_none(c)
                if v is None:
                    raise BagError(f"{p}: <data> row {r + 1}: {mnemonics[k]} {c!r} is not a number")
                values[k, r] = v
    if naive:
        notes.append("note: the ISO-8601 index gives no UTC offset; taken as UTC")
    channels = []
    for k, m in enumerate(mnemonics):
        if k == ti:
            continue
        null = _float_or_none(infos.get(m, ("", log_null, ""))[1] or log_null)
        channels.append(Channel(m, unit_of[k], values[k], (null,) if null is not None else ()))
    return FieldLog(str(p), "witsml", index, unit_name, t_ns, tuple(channels), np.zeros(n, dtype=np.int64),
                    tuple(notes))
