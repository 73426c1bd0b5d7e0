"""Which bag a path is, and the readers: a protocol and a table of formats. No rclpy here.

:func:`locate` looks at a path (a rosbag2 directory, its ``metadata.yaml``, a bare
``.mcap``, ``.db3`` or ROS 1 ``.bag`` file) and says which format it is and which storage
files hold it. :data:`READERS` maps each format to the :class:`BagReader` that reads it:

==================  ============================================================
``rosbag2/mcap``    :class:`McapReader` (tolerant scanner, :mod:`.mcapscan`)
``mcap``            :class:`McapReader`
``rosbag2/sqlite3`` :class:`Sqlite3Reader` (the ``sqlite3`` module, rosbag2's schema)
``rosbag2/any``     :class:`RosbagsReader` (compressed rosbag2 bags, via rosbags)
``ros1``            :class:`RosbagsReader`
==================  ============================================================

Topics of sqlite3 bags are matched by name, not by their QoS text: rosbag2 writes the
QoS of a topic into both ``metadata.yaml`` and the ``.db3``, and the two texts often differ
(rosbag2's own test bags), which must not hide a topic's messages. A count that disagrees
with ``metadata.yaml`` is reported in :attr:`BagContents.warnings`.
"""

from __future__ import annotations

import logging
import os
import re
import sqlite3
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from ..errors import BagError
from .bagmodel import BagContents, TopicData
from .mcapscan import MCAP_MAGIC, McapChannel, McapScan, scan_mcap
from .rosbag2meta import METADATA, qos_from_text, read_metadata

__all__ = ["BagLocation", "BagReader", "locate", "open_bag", "READERS", "FORMATS", "typestore_from_schemas",
           "McapReader", "Sqlite3Reader", "RosbagsReader", "EXPECTED"]

log = logging.getLogger(__name__)

_ROS1_MAGIC = b"#ROSBAG V2.0\n"
_SQLITE_MAGIC = b"SQLite format 3\x00"
EXPECTED = "expected a rosbag2 directory (metadata.yaml + .mcap/.db3), a .mcap or .db3 file or a ROS 1 .bag file"

Keep = Callable[[str], bool] | None


@dataclass(frozen=True)
class BagLocation:
    """A bag found on disk. ``kind`` is a key of :data:`READERS`; ``metadata`` is the
    ``rosbag2_bagfile_information`` mapping when there is a ``metadata.yaml``; ``note``
    says what is missing (e.g. no ``metadata.yaml``)."""

    kind: str
    path: Path
    files: tuple[Path, ...]
    note: str | None = None
    metadata: dict[str, Any] | None = None


class BagReader(Protocol):
    """Reads one format: every topic's counts and times, and the payloads of the topics ``keep`` accepts
    (all when ``keep`` is None)."""

    def read(self, loc: BagLocation, keep: Keep) -> BagContents: ...


def _natural_key(p: Path) -> list[object]:
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", p.name)]


def locate(path: str | os.PathLike[str]) -> BagLocation:
    """Which format ``path`` is and its storage files; BagError when it is not a bag."""
    p = Path(path).expanduser()
    if not p.exists():
        raise BagError(f"no such bag: {p} ({EXPECTED})")
    if p.is_file() and p.name == METADATA:
        p = p.parent
    if p.is_dir():
        if (p / METADATA).is_file():
            info = read_metadata(p)
            storage = str(info.get("storage_identifier", ""))
            rel = info.get("relative_file_paths") or []
            if not isinstance(rel, list) or not all(isinstance(x, str) and x for x in rel):
                raise BagError(f"bag {p}: metadata.yaml has a malformed relative_file_paths ({rel!r}); "
                               f"move it away (or run 'drill-twin bag repair {p}' for MCAP storage)")
            files = tuple(p / Path(x).name for x in rel)
            missing = [f.name for f in files if not f.exists()]
            if missing:
                raise BagError(f"bag {p}: metadata.yaml lists files that are missing: {', '.join(missing)}")
            compressed = bool(info.get("compression_mode") or "") and str(info.get("compression_mode")).lower() != "none"
            if storage == "mcap" and not compressed and files:
                return BagLocation("rosbag2/mcap", p, files, None, info)
            if storage == "sqlite3" and not compressed and files:
                return BagLocation("rosbag2/sqlite3", p, files, None, info)
            if storage in ("mcap", "sqlite3"):
                return BagLocation("rosbag2/any", p, files, None, info)
            raise BagError(f"bag {p}: storage {storage!r} is not supported (mcap or sqlite3)")
        mcaps = tuple(sorted(p.glob("*.mcap"), key=_natural_key))
        if mcaps:
            return BagLocation("rosbag2/mcap", p, mcaps, f"metadata.yaml missing (recorder did not close the bag; "
                                                         f"'drill-twin bag repair {p}' rewrites it)")
        dbs = tuple(sorted(p.glob("*.db3"), key=_natural_key))
        if dbs:
            return BagLocation("rosbag2/sqlite3", p, dbs, None)
        raise BagError(f"not a bag: directory {p} has no metadata.yaml and no .mcap or .db3 file ({EXPECTED})")
    try:
        with open(p, "rb") as fh:
            head = fh.read(16)
    except OSError as err:
        raise BagError(f"cannot open {p}: {err.strerror}") from err
    if head.startswith(MCAP_MAGIC):
        return BagLocation("mcap", p, (p,))
    if head.startswith(_ROS1_MAGIC):
        return BagLocation("ros1", p, (p,))
    if head.startswith(_SQLITE_MAGIC):
        if (p.parent / METADATA).is_file():
            loc = locate(p.parent)
            if p.resolve() in {f.resolve() for f in loc.files}:
                return loc
        return BagLocation("rosbag2/sqlite3", p, (p,))  # a bare .db3: the file holds all a reader needs
    if not head:
        raise BagError(f"not a bag: {p} is an empty file ({EXPECTED})")
    raise BagError(f"not a bag: {p} ({EXPECTED}; its first bytes are {head[:8]!r})")


def typestore_from_schemas(schemas: Iterable[tuple[str, str, str]]) -> Any:
    """rosbags' Kilted typestore plus the (msgtype, encoding, text) definitions a bag carries
    (``ros2msg`` or ``ros2idl``); a definition that does not parse only loses that type."""
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    typs: dict[str, Any] = {}
    for msgtype, encoding, text in schemas:
        if not msgtype or not text:
            continue
        try:
            if encoding == "ros2msg":
                typs.update(get_types_from_msg(text, msgtype))
            elif encoding == "ros2idl":
                sep = "=" * 80 + "\n"
                parts = text.split(sep)[1:] if text.startswith(sep) else [text]
                for part in parts:
                    typs.update(get_types_from_idl(part.split("\n", 1)[1] if part.startswith("IDL: ") else part))
        except Exception as err:  # noqa: BLE001 - a bad schema only loses that type's decoding
            log.debug("schema of %s unreadable: %s", msgtype, err)
    try:
        store.register(typs)
    except Exception as err:  # noqa: BLE001 - conflicting definitions: keep the store's own
        log.debug("cannot register bag types: %s", err)
        for name, typ in typs.items():
            try:
                store.register({name: typ})
            except Exception:  # noqa: BLE001
                pass
    return store


def _count_warnings(loc: BagLocation, topics: dict[str, TopicData]) -> list[str]:
    """Where the counts read disagree with metadata.yaml's."""
    if not loc.metadata:
        return []
    out: list[str] = []
    listed: dict[str, int] = {}
    for entry in loc.metadata.get("topics_with_message_count") or []:
        try:
            listed[str(entry["topic_metadata"]["name"])] = int(entry["message_count"])
        except (KeyError, TypeError, ValueError):
            continue
    for name, n in sorted(listed.items()):
        got = topics[name].count if name in topics else 0
        if got != n:
            out.append(f"metadata.yaml counts {n} messages on {name}, the storage holds {got}")
    for name in sorted(set(topics) - set(listed)):
        if topics[name].count:
            out.append(f"topic {name} ({topics[name].count} messages) is not in metadata.yaml")
    total = loc.metadata.get("message_count")
    got_total = sum(t.count for t in topics.values())
    if isinstance(total, int) and total != got_total and not out:
        out.append(f"metadata.yaml counts {total} messages in all, the storage holds {got_total}")
    return out


# --------------------------------------------------------------------------- MCAP
class McapReader:
    """MCAP storage (a rosbag2 MCAP directory or a bare ``.mcap``), read with :func:`scan_mcap`."""

    def read(self, loc: BagLocation, keep: Keep) -> BagContents:
        topics: dict[str, TopicData] = {}
        all_channels: list[McapChannel] = []
        damages = [loc.note] if loc.note else []
        for f in loc.files:
            scan: McapScan = scan_mcap(f, None if keep is None else (lambda ch: keep(ch.topic)))
            if scan.profile not in ("ros2", ""):
                raise BagError(f"{f}: MCAP profile is {scan.profile!r}, not a ROS 2 bag (profile 'ros2')")
            for cid, ch in scan.channels.items():
                all_channels.append(ch)
                md = scan.messages[cid]
                acc = topics.get(ch.topic)
                if acc is None:
                    acc = topics[ch.topic] = TopicData(ch.topic, ch.msgtype, keep=keep is None or keep(ch.topic),
                                                       encoding=ch.message_encoding)
                elif (acc.msgtype != ch.msgtype or acc.encoding != ch.message_encoding) and md.count:
                    acc.extra_types.add(ch.msgtype if acc.msgtype != ch.msgtype else f"{ch.msgtype} ({ch.message_encoding})")
                if md.count:
                    acc.count += md.count
                    acc.start = min(acc.start, md.start)
                    acc.end = max(acc.end, md.end)
                    acc.t.extend(md.times)
                    acc.raw.extend(md.data)
            if scan.damage:
                damages.append(f"{f.name}: {scan.damage}" if loc.kind != "mcap" else scan.damage)
        store = typestore_from_schemas((ch.msgtype, ch.schema_encoding, ch.schema_text) for ch in all_channels)
        for acc in topics.values():
            acc.fielddefs = store.fielddefs.get(acc.msgtype)
        qos = {ch.topic: qos_from_text(ch.metadata.get("offered_qos_profiles", "")) for ch in all_channels}
        c = BagContents(loc.path, loc.kind, loc.files, topics, "; ".join(damages) or None, True, store,
                        store.deserialize_cdr, qos)
        if not damages:
            c.warnings.extend(_count_warnings(loc, topics))
        return c


# --------------------------------------------------------------------------- sqlite3
class Sqlite3Reader:
    """rosbag2 sqlite3 storage (a directory of ``.db3`` files, with or without ``metadata.yaml``,
    or one bare ``.db3``), read with Python's ``sqlite3`` in rosbag2's schema: a ``topics`` table
    (id, name, type, serialization_format[, offered_qos_profiles[, type_description_hash]]),
    ``messages`` (id, topic_id, timestamp, data) and, since Iron, ``message_definitions``."""

    def read(self, loc: BagLocation, keep: Keep) -> BagContents:
        topics: dict[str, TopicData] = {}
        qos: dict[str, tuple[dict[str, Any], ...]] = {}
        schemas: list[tuple[str, str, str]] = []
        for f in loc.files:
            self._read_file(f, keep, topics, qos, schemas)
        store = typestore_from_schemas(schemas)
        for acc in topics.values():
            acc.fielddefs = store.fielddefs.get(acc.msgtype)
        c = BagContents(loc.path, "rosbag2/sqlite3", loc.files, topics, loc.note, True, store, store.deserialize_cdr,
                        qos)
        c.warnings.extend(_count_warnings(loc, topics))
        return c

    @staticmethod
    def _read_file(f: Path, keep: Keep, topics: dict[str, TopicData], qos: dict[str, tuple[dict[str, Any], ...]],
                   schemas: list[tuple[str, str, str]]) -> None:
        try:
            db = sqlite3.connect(f"file:{f}?mode=ro&immutable=1", uri=True)
        except sqlite3.Error as err:
            raise BagError(f"cannot open {f} as a sqlite3 bag: {err}") from err
        try:
            tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            if not {"topics", "messages"} <= tables:
                raise BagError(f"{f} is a sqlite3 file but not a rosbag2 bag (no topics/messages tables)")
            cols = [r[1] for r in db.execute("PRAGMA table_info(topics)")]
            want = ["id", "name", "type", "serialization_format"]
            if not set(want) <= set(cols):
                raise BagError(f"{f}: its topics table lacks {', '.join(sorted(set(want) - set(cols)))}")
            extra = ", offered_qos_profiles" if "offered_qos_profiles" in cols else ""
            by_id: dict[int, TopicData] = {}
            for row in db.execute(f"SELECT id, name, type, serialization_format{extra} FROM topics"):
                tid, name, msgtype, fmt = int(row[0]), str(row[1]), str(row[2]), str(row[3])
                acc = topics.get(name)
                if acc is None:
                    acc = topics[name] = TopicData(name, msgtype, keep=keep is None or keep(name), encoding=fmt)
                elif acc.msgtype != msgtype:
                    acc.extra_types.add(msgtype)
                if extra and row[4]:
                    qos.setdefault(name, qos_from_text(str(row[4])))
                by_id[tid] = acc
            if "message_definitions" in tables:
                schemas.extend((str(a), str(b), str(c)) for a, b, c in db.execute(
                    "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"))
            kept = [tid for tid, acc in by_id.items() if acc.keep]
            for tid, n, lo, hi in db.execute(
                    "SELECT topic_id, count(*), min(timestamp), max(timestamp) FROM messages GROUP BY topic_id"):
                acc = by_id.get(int(tid))
                if acc is None:
                    raise BagError(f"{f}: {n} messages name topic id {tid}, which its topics table lacks")
                if not acc.keep:
                    acc.count += int(n)
                    acc.start = min(acc.start, int(lo))
                    acc.end = max(acc.end, int(hi))
            if kept:
                marks = ",".join("?" * len(kept))
                for tid, t, data in db.execute(f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN ({marks}) "
                                               "ORDER BY timestamp, id", kept):
                    by_id[int(tid)].add(int(t), bytes(data))
        except sqlite3.DatabaseError as err:
            raise BagError(f"cannot read {f} as a rosbag2 sqlite3 bag: {err}") from err
        finally:
            db.close()


# --------------------------------------------------------------------------- rosbags (ROS 1, compressed rosbag2)
class RosbagsReader:
    """ROS 1 bags and compressed rosbag2 bags, through rosbags' AnyReader."""

    def read(self, loc: BagLocation, keep: Keep) -> BagContents:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        topics: dict[str, TopicData] = {}
        try:
            with AnyReader([loc.path], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
                fmt = "ros1" if not reader.is2 else f"rosbag2/{(loc.metadata or {}).get('storage_identifier', 'sqlite3')}"
                store = reader.typestore
                for conn in reader.connections:
                    acc = topics.get(conn.topic)
                    if acc is None:
                        acc = topics[conn.topic] = TopicData(conn.topic, conn.msgtype, store.fielddefs.get(conn.msgtype),
                                                             keep=keep is None or keep(conn.topic),
                                                             encoding="cdr" if reader.is2 else "ros1")
                    elif acc.msgtype != conn.msgtype:
                        acc.extra_types.add(conn.msgtype)
                if reader.connections:
                    for conn, t, raw in reader.messages(connections=reader.connections):
                        topics[conn.topic].add(int(t), bytes(raw))
                deser = store.deserialize_cdr if reader.is2 else store.deserialize_ros1
                c = BagContents(loc.path, fmt, loc.files, topics, None, bool(reader.is2), store, deser)
                c.warnings.extend(_count_warnings(loc, topics))
                return c
        except BagError:
            raise
        except Exception as err:  # noqa: BLE001 - rosbags raises many types; translate them all
            raise BagError(f"cannot read bag {loc.path}: {err}") from err


#: format -> its reader (what :func:`open_bag` dispatches on).
READERS: dict[str, BagReader] = {
    "rosbag2/mcap": McapReader(),
    "mcap": McapReader(),
    "rosbag2/sqlite3": Sqlite3Reader(),
    "rosbag2/any": RosbagsReader(),
    "ros1": RosbagsReader(),
}

#: Formats :func:`~drill_twin.io.bags.bag_info` reports.
FORMATS = ("rosbag2/mcap", "rosbag2/sqlite3", "mcap", "ros1")


def open_bag(path: str | os.PathLike[str], keep: Keep) -> BagContents:
    """Locate ``path`` and read it with its format's reader."""
    loc = locate(path)
    return READERS[loc.kind].read(loc, keep)
