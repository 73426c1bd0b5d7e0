"""Repair of MCAP bags left behind by a killed recorder. No rclpy here.

A rosbag2 MCAP directory whose ``metadata.yaml`` was never written (or cannot be read),
or whose ``.mcap`` has no footer or a cut-off last chunk, becomes a complete bag again:
every readable message is copied into a closed MCAP file (the original kept as
``NAME.mcap.damaged``) and ``metadata.yaml`` is rebuilt from the files' contents.
A closed file (footer and summary intact) with a damaged chunk is left as it is: readers
skip that chunk by the summary's chunk index, and a rewrite would only make the loss
permanent.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..errors import BagError
from .bagformats import locate, typestore_from_schemas
from .bagmodel import RepairResult
from .bagread import bag_info
from .mcapscan import scan_mcap
from .mcapwrite import McapStreamWriter
from .rosbag2meta import METADATA, TopicRecord, qos_from_text, write_metadata

__all__ = ["repair_bag"]


def repair_bag(path: str | os.PathLike[str]) -> RepairResult:
    """Make a damaged MCAP bag whole again; returns what was done.

    For a rosbag2 MCAP directory: every ``.mcap`` that was not closed (no footer, or a
    truncated last chunk) is rewritten with everything readable up to the damage, the
    original kept as ``<name>.mcap.damaged``; then ``metadata.yaml`` is (re)written from
    the files' contents. For a bare ``.mcap`` file the same rewrite is done in place.
    An intact bag is left untouched. Other formats raise :class:`BagError`.
    """
    actions: list[str] = []
    try:
        loc = locate(path)
    except BagError:
        d = Path(path).expanduser()
        d = d.parent if d.name == METADATA else d
        if not (d.is_dir() and (d / METADATA).is_file() and list(d.glob("*.mcap"))):
            raise
        bad = d / (METADATA + ".bad")
        os.replace(d / METADATA, bad)  # unreadable metadata.yaml: rebuild it from the .mcap files
        actions.append(f"moved the unreadable metadata.yaml to {bad.name}")
        loc = locate(d)
    kind, p, files, note = loc.kind, loc.path, loc.files, loc.note
    if kind not in ("mcap", "rosbag2/mcap"):
        raise BagError(f"repair handles MCAP bags only; {p} is {kind.replace('rosbag2/any', 'a rosbag2 sqlite3 bag')}")
    records: list[TopicRecord] = []
    file_rows: list[tuple[str, int, int, int]] = []
    per_topic: dict[str, list[Any]] = {}
    for f in files:
        scan = scan_mcap(f, lambda _ch: False)
        if scan.damage and scan.closed:
            actions.append(f"left {f.name} as it is: it is closed (footer and summary intact) and readers skip its "
                           f"damage ({scan.damage}); a rewrite would only make the loss permanent")
        elif scan.damage:
            kept = _rewrite_mcap(f, f.with_name(f.name + ".damaged"))
            actions.append(f"rewrote {f.name} with {kept} messages read before the damage ({scan.damage}); "
                           f"original kept as {f.name}.damaged")
            scan = scan_mcap(f, lambda _ch: False)
        used = [scan.messages[c] for c in scan.channels if scan.messages[c].count]
        file_rows.append((f.relative_to(p).as_posix() if kind != "mcap" else f.name,
                          min((m.start for m in used), default=0), max((m.end for m in used), default=0),
                          scan.message_count))
        for cid, ch in scan.channels.items():
            agg = per_topic.setdefault(ch.topic, [ch, 0])
            agg[1] += scan.messages[cid].count
    rewrote = any(a.startswith("rewrote") or a.startswith("moved") for a in actions)
    if kind == "rosbag2/mcap":
        if note is not None or rewrote:
            store = typestore_from_schemas((row[0].msgtype, row[0].schema_encoding, row[0].schema_text)
                                           for row in per_topic.values())
            for topic, (ch, n) in per_topic.items():
                try:
                    digest = store.hash_rihs01(ch.msgtype)
                except Exception:  # noqa: BLE001 - unknown type: no hash
                    digest = ""
                records.append(TopicRecord(topic, ch.msgtype, n, digest,
                                           offered_qos_profiles=qos_from_text(ch.metadata.get("offered_qos_profiles", ""))))
            write_metadata(p, file_rows, records)
            actions.append("wrote metadata.yaml" + (" (it was missing)" if note else ""))
    if not actions:
        actions.append("nothing to repair: the bag is intact")
    return RepairResult(path=p, actions=tuple(actions), info=bag_info(p))


def _rewrite_mcap(f: Path, backup: Path) -> int:
    """Copy the readable part of ``f`` into a complete MCAP file (messages in log-time order);
    keep the original as ``backup``."""
    if backup.exists():
        raise BagError(f"{backup} exists already (an earlier repair?); move it away first")
    scan = scan_mcap(f)
    tmp = f.with_name(f.name + ".repairing")
    tmp.unlink(missing_ok=True)
    w = McapStreamWriter(tmp)
    try:
        rows: list[tuple[int, int, int, bytes]] = []
        for cid, ch in scan.channels.items():
            new = w.add_channel(ch.topic, ch.msgtype, schema_text=ch.schema_text,
                                schema_encoding=ch.schema_encoding or "ros2msg", type_hash="",
                                qos=qos_from_text(ch.metadata.get("offered_qos_profiles", "")))
            md = scan.messages[cid]
            rows.extend((t, len(rows) + i, new, d) for i, (t, d) in enumerate(zip(md.times, md.data)))
        rows.sort(key=lambda r: (r[0], r[1]))
        for t, _i, new, d in rows:
            w.write(new, t, d)
        w.close()
        os.replace(f, backup)
        os.replace(tmp, f)
    except BaseException:
        w.close()
        tmp.unlink(missing_ok=True)
        raise
    return w.message_count
