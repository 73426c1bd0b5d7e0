"""Bags of numeric time series: read, inspect, write and repair. No rclpy here.

Reads:

* rosbag2 directories (``metadata.yaml`` + storage files), MCAP or sqlite3 storage;
* bare ROS 2 ``.mcap`` files;
* ROS 1 ``.bag`` files;
* a rosbag2 MCAP directory whose ``metadata.yaml`` was never written (recorder killed),
  and MCAP files truncated mid-chunk: read up to the damage (see :attr:`BagInfo.damage`).

MCAP storage is read with the ``mcap`` library (record by record, so a truncated file
still yields everything before the damage); sqlite3 and ROS 1 with rosbags' AnyReader.

Times are int64 nanoseconds: the *log* (receive) time the bag stores for each message,
in the order the storage yields them (not re-sorted, so a log whose time goes backwards
stays visible). Values are raw: no unit conversion.

Topic names: a requested name matches a bag topic exactly, or up to the leading ``/``
(``dmm/tob`` matches ``/dmm/tob``), or, for a relative name, as the unique suffix of a
namespaced topic (``dmm/tob`` matches ``/rig1/dmm/tob``). Every failure is a
:class:`~drill_twin.errors.BagError` with a message that says what was found.
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BagError
from .mcapscan import MCAP_MAGIC, McapChannel, McapScan, scan_mcap
from .numeric import data_field_kind, decode_scalar_only
from .bagwrite import write_float_bag, write_float_bag1, write_float_mcap
from .rosbag2meta import METADATA, qos_from_text, read_metadata

__all__ = [
    "FloatSeries",
    "TopicInfo",
    "BagInfo",
    "RepairResult",
    "read_float_series",
    "bag_info",
    "format_info",
    "write_float_bag",
    "write_float_mcap",
    "write_float_bag1",
    "repair_bag",
    "match_topic",
    "read_raw",
    "RawTopic",
    "RawMessages",
    "FORMATS",
]

log = logging.getLogger(__name__)

#: Formats :func:`bag_info` reports.
FORMATS = ("rosbag2/mcap", "rosbag2/sqlite3", "mcap", "ros1")

_ROS1_MAGIC = b"#ROSBAG V2.0\n"
_SQLITE_MAGIC = b"SQLite format 3\x00"
_EXPECTED = "expected a rosbag2 directory (metadata.yaml + .mcap/.db3), a .mcap file or a ROS 1 .bag file"


# --------------------------------------------------------------------------- records
@dataclass(frozen=True)
class FloatSeries:
    """One topic's samples. ``t_ns``: int64 log time [ns since epoch, or sim time]; ``values``: float64, as logged."""

    topic: str
    msgtype: str
    t_ns: NDArray[np.int64]
    values: NDArray[np.float64]

    def __post_init__(self) -> None:
        if self.t_ns.ndim != 1 or self.values.ndim != 1 or self.t_ns.shape != self.values.shape:
            raise BagError(f"FloatSeries {self.topic}: t_ns and values must be 1-D of one length, "
                           f"got {self.t_ns.shape} and {self.values.shape}")

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @property
    def t_s(self) -> NDArray[np.float64]:
        """Log time [s] relative to this series' first sample."""
        if len(self) == 0:
            return np.empty(0)
        return (self.t_ns - self.t_ns[0]).astype(np.float64) * 1e-9


@dataclass(frozen=True)
class TopicInfo:
    """A topic in a bag: count and first/last log time [ns]."""

    name: str
    msgtype: str
    count: int
    start_ns: int
    end_ns: int
    numeric: bool

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) * 1e-9 if self.count else 0.0

    @property
    def rate_hz(self) -> float:
        """Mean message rate [Hz]: (count - 1) / (last - first); 0 with fewer than two messages."""
        d = self.duration_s
        return (self.count - 1) / d if self.count > 1 and d > 0 else 0.0


@dataclass(frozen=True)
class BagInfo:
    """What :func:`bag_info` found. ``damage`` is None for an intact, closed bag."""

    path: Path
    format: str
    files: tuple[Path, ...]
    topics: tuple[TopicInfo, ...]
    damage: str | None = None

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics)

    @property
    def start_ns(self) -> int:
        used = [t.start_ns for t in self.topics if t.count]
        return min(used) if used else 0

    @property
    def end_ns(self) -> int:
        used = [t.end_ns for t in self.topics if t.count]
        return max(used) if used else 0

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9

    def topic(self, name: str) -> TopicInfo:
        """The topic ``name`` (same matching as :func:`read_float_series`)."""
        actual = match_topic(name, [t.name for t in self.topics], self.path, self._listing())
        return next(t for t in self.topics if t.name == actual)

    def _listing(self) -> str:
        return _listing(self.topics)


@dataclass(frozen=True)
class RepairResult:
    """What :func:`repair_bag` did."""

    path: Path
    actions: tuple[str, ...]
    info: BagInfo


# --------------------------------------------------------------------------- opening
@dataclass
class _Acc:
    """Per-topic accumulator while reading."""

    name: str
    msgtype: str
    fielddefs: Any = None
    count: int = 0
    start: int = 2**63 - 1
    end: int = 0
    keep: bool = False
    t: list[int] = field(default_factory=list)
    raw: list[bytes] = field(default_factory=list)
    extra_types: set[str] = field(default_factory=set)

    def add(self, t: int, raw: bytes) -> None:
        self.count += 1
        if t < self.start:
            self.start = t
        if t > self.end:
            self.end = t
        if self.keep:
            self.t.append(t)
            self.raw.append(raw)


@dataclass
class _Contents:
    path: Path
    format: str
    files: tuple[Path, ...]
    topics: dict[str, _Acc]
    damage: str | None
    cdr: bool
    typestore: Any
    deserialize: Callable[[bytes, str], Any] | None = None
    qos: dict[str, tuple[dict[str, Any], ...]] = field(default_factory=dict)


def _natural_key(p: Path) -> list[object]:
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", p.name)]


def _resolve(path: str | os.PathLike[str]) -> tuple[str, Path, tuple[Path, ...], str | None]:
    """(kind, bag path, storage files, note) where kind is one of FORMATS or 'rosbag2/any'."""
    p = Path(path).expanduser()
    if not p.exists():
        raise BagError(f"no such bag: {p} ({_EXPECTED})")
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
            if storage == "mcap" and not (info.get("compression_mode") or "") and files:
                return "rosbag2/mcap", p, files, None
            if storage in ("mcap", "sqlite3"):
                return "rosbag2/any", p, files, None
            raise BagError(f"bag {p}: storage {storage!r} is not supported (mcap or sqlite3)")
        mcaps = tuple(sorted(p.glob("*.mcap"), key=_natural_key))
        if mcaps:
            return "rosbag2/mcap", p, mcaps, f"metadata.yaml missing (recorder did not close the bag; " \
                                             f"'drill-twin bag repair {p}' rewrites it)"
        if list(p.glob("*.db3")):
            raise BagError(f"bag {p} has .db3 storage but no metadata.yaml; sqlite3 bags cannot be read without it")
        raise BagError(f"not a bag: directory {p} has no metadata.yaml and no .mcap file ({_EXPECTED})")
    try:
        with open(p, "rb") as fh:
            head = fh.read(16)
    except OSError as err:
        raise BagError(f"cannot open {p}: {err.strerror}") from err
    if head.startswith(MCAP_MAGIC):
        return "mcap", p, (p,), None
    if head.startswith(_ROS1_MAGIC):
        return "ros1", p, (p,), None
    if head.startswith(_SQLITE_MAGIC):
        if (p.parent / METADATA).is_file():
            return _resolve(p.parent)
        raise BagError(f"{p} is a sqlite3 file without a metadata.yaml next to it; give the rosbag2 directory")
    if not head:
        raise BagError(f"not a bag: {p} is an empty file ({_EXPECTED})")
    raise BagError(f"not a bag: {p} ({_EXPECTED}; its first bytes are {head[:8]!r})")


def _typestore_from_mcap(channels: Iterable[McapChannel]) -> Any:
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    typs: dict[str, Any] = {}
    for ch in channels:
        if not ch.msgtype or not ch.schema_text:
            continue
        try:
            if ch.schema_encoding == "ros2msg":
                typs.update(get_types_from_msg(ch.schema_text, ch.msgtype))
            elif ch.schema_encoding == "ros2idl":
                sep = "=" * 80 + "\n"
                parts = ch.schema_text.split(sep)[1:] if ch.schema_text.startswith(sep) else [ch.schema_text]
                for part in parts:
                    typs.update(get_types_from_idl(part.split("\n", 1)[1] if part.startswith("IDL: ") else part))
        except Exception as err:  # noqa: BLE001 - a bad schema only loses that type's decoding
            log.debug("schema of %s unreadable: %s", ch.msgtype, err)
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


def _open(path: str | os.PathLike[str], keep: Callable[[str], bool] | None) -> _Contents:
    kind, p, files, note = _resolve(path)
    if kind in ("mcap", "rosbag2/mcap"):
        return _open_mcap(kind, p, files, note, keep)
    return _open_any(kind, p, files, keep)


def _open_mcap(kind: str, p: Path, files: tuple[Path, ...], note: str | None,
               keep: Callable[[str], bool] | None) -> _Contents:
    topics: dict[str, _Acc] = {}
    all_channels: list[McapChannel] = []
    damages = [note] if note else []
    for f in files:
        scan: McapScan = scan_mcap(f, None if keep is None else (lambda ch: keep(ch.topic)))
        if scan.profile not in ("ros2", ""):
            raise BagError(f"{f}: MCAP profile is {scan.profile!r}, not a ROS 2 bag (profile 'ros2')")
        for cid, ch in scan.channels.items():
            all_channels.append(ch)
            md = scan.messages[cid]
            acc = topics.get(ch.topic)
            if acc is None:
                acc = topics[ch.topic] = _Acc(ch.topic, ch.msgtype, keep=keep is None or keep(ch.topic))
            elif acc.msgtype != ch.msgtype and md.count:
                acc.extra_types.add(ch.msgtype)
            if md.count:
                acc.count += md.count
                acc.start = min(acc.start, md.start)
                acc.end = max(acc.end, md.end)
                acc.t.extend(md.times)
                acc.raw.extend(md.data)
        if scan.damage:
            damages.append(f"{f.name}: {scan.damage}" if kind != "mcap" else scan.damage)
    store = _typestore_from_mcap(all_channels)
    for acc in topics.values():
        acc.fielddefs = store.fielddefs.get(acc.msgtype)
    qos = {ch.topic: qos_from_text(ch.metadata.get("offered_qos_profiles", "")) for ch in all_channels}
    return _Contents(p, "mcap" if kind == "mcap" else "rosbag2/mcap", files, topics,
                     "; ".join(damages) or None, True, store, store.deserialize_cdr, qos)


def _open_any(kind: str, p: Path, files: tuple[Path, ...], keep: Callable[[str], bool] | None) -> _Contents:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    topics: dict[str, _Acc] = {}
    try:
        with AnyReader([p], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
            fmt = "ros1" if not reader.is2 else f"rosbag2/{_storage_of(p)}"
            store = reader.typestore
            for conn in reader.connections:
                acc = topics.get(conn.topic)
                if acc is None:
                    acc = topics[conn.topic] = _Acc(conn.topic, conn.msgtype, store.fielddefs.get(conn.msgtype),
                                                    keep=keep is None or keep(conn.topic))
                elif acc.msgtype != conn.msgtype:
                    acc.extra_types.add(conn.msgtype)
            if reader.connections:
                for conn, t, raw in reader.messages(connections=reader.connections):
                    topics[conn.topic].add(int(t), bytes(raw))
            deser = store.deserialize_cdr if reader.is2 else store.deserialize_ros1
            return _Contents(p, fmt, files, topics, None, bool(reader.is2), store, deser)
    except BagError:
        raise
    except Exception as err:  # noqa: BLE001 - rosbags raises many types; translate them all
        raise BagError(f"cannot read bag {p}: {err}") from err


def _storage_of(p: Path) -> str:
    if p.is_dir():
        try:
            return str(read_metadata(p).get("storage_identifier", "sqlite3"))
        except BagError:
            return "sqlite3"
    return "sqlite3"


# --------------------------------------------------------------------------- topics
def _listing(topics: Iterable[TopicInfo | _Acc]) -> str:
    parts = [f"{t.name} ({t.msgtype}, {t.count} msgs)" for t in sorted(topics, key=lambda t: t.name)]
    return ", ".join(parts) if parts else "no topics at all"


def match_topic(requested: str, names: Sequence[str], path: Path | str = "", listing: str | None = None) -> str:
    """The bag topic that ``requested`` names (exact, up to a leading '/', or unique namespaced suffix)."""
    if requested in names:
        return requested
    bare = requested.lstrip("/")
    same = [n for n in names if n.lstrip("/") == bare]
    if len(same) == 1:
        return same[0]
    cand = same or ([n for n in names if n.endswith("/" + bare)] if not requested.startswith("/") else [])
    if len(cand) == 1:
        return cand[0]
    what = listing if listing is not None else ", ".join(names) or "no topics at all"
    if len(cand) > 1:
        raise BagError(f"topic {requested!r} is ambiguous in {path}: it matches {', '.join(cand)}; give the full name")
    raise BagError(f"topic {requested!r} not in {path}; the bag has: {what}")


def _could_match(requested: Sequence[str]) -> Callable[[str], bool]:
    bares = [r.lstrip("/") for r in requested]
    rel = [r.lstrip("/") for r in requested if not r.startswith("/")]

    def keep(name: str) -> bool:
        b = name.lstrip("/")
        return b in bares or any(b.endswith("/" + r) for r in rel)

    return keep


# --------------------------------------------------------------------------- reading
def read_float_series(path: str | os.PathLike[str], topics: Sequence[str] | None = None) -> dict[str, FloatSeries]:
    """Read numeric ``data`` topics of a bag into :class:`FloatSeries`, keyed by the requested names.

    ``topics=None`` reads every topic whose type has a numeric ``data`` field (keyed by
    the bag's topic names). Raises :class:`BagError`: missing file, not a bag, empty bag,
    topic absent (the message lists what is there, with types), wrong type (no numeric
    ``data`` field), a topic with no messages, undecodable messages.
    A damaged bag (no metadata.yaml, truncated MCAP) is read up to the damage and the
    damage logged as a warning (:func:`bag_info` reports it in ``BagInfo.damage``).
    """
    if isinstance(topics, str):
        topics = [topics]
    c = _open(path, None if topics is None else _could_match(list(topics)))
    if c.damage:
        log.warning("bag %s is damaged, read up to the damage: %s", c.path, c.damage)
    if sum(a.count for a in c.topics.values()) == 0:
        raise BagError(f"empty bag: {c.path} holds no messages (topics: {_listing(c.topics.values())})")
    if topics is None:
        wanted = {a.name: a.name for a in c.topics.values() if data_field_kind(a.fielddefs)[0] and a.count}
        if not wanted:
            raise BagError(f"bag {c.path} has no topic with a numeric 'data' field; it has: {_listing(c.topics.values())}")
    else:
        names = list(c.topics)
        wanted = {r: match_topic(r, names, c.path, _listing(c.topics.values())) for r in topics}
    out: dict[str, FloatSeries] = {}
    for req, name in wanted.items():
        out[req] = _series(c, c.topics[name])
    return out


def _numeric_listing(c: _Contents) -> str:
    num = [a for a in c.topics.values() if data_field_kind(a.fielddefs)[0]]
    return _listing(num) if num else "none"


def _series(c: _Contents, acc: _Acc) -> FloatSeries:
    if acc.extra_types:
        raise BagError(f"topic {acc.name} in {c.path} carries several types: "
                       f"{', '.join(sorted({acc.msgtype, *acc.extra_types}))}")
    prim, only = data_field_kind(acc.fielddefs)
    if prim is None:
        why = "unknown to the bag's type definitions" if acc.fielddefs is None else "has no numeric 'data' field"
        raise BagError(f"topic {acc.name} in {c.path} has type {acc.msgtype}, which {why} "
                       f"(need std_msgs/msg/Float64, Float32 or a type with a numeric 'data'); "
                       f"numeric topics in this bag: {_numeric_listing(c)}")
    if acc.count == 0:
        raise BagError(f"topic {acc.name} in {c.path} has no messages")
    t = np.asarray(acc.t, dtype=np.int64)
    try:
        if only:
            values = decode_scalar_only(acc.raw, prim, cdr=c.cdr)
        else:
            assert c.deserialize is not None
            values = np.array([float(c.deserialize(r, acc.msgtype).data) for r in acc.raw], dtype=np.float64)
    except Exception as err:  # noqa: BLE001 - a corrupt message: say which topic
        raise BagError(f"topic {acc.name} in {c.path}: cannot decode {acc.msgtype} messages ({err})") from err
    return FloatSeries(topic=acc.name, msgtype=acc.msgtype, t_ns=t, values=values)


# --------------------------------------------------------------------------- raw (player)
@dataclass(frozen=True)
class RawTopic:
    """A topic to republish: bag name, ROS 2 type, offered QoS profiles as recorded (may be empty)."""

    name: str
    msgtype: str
    qos: tuple[dict[str, Any], ...] = ()


@dataclass(frozen=True)
class RawMessages:
    """Serialized ROS 2 (CDR) messages of a bag in log-time order (stable for equal times).

    ``topic_index[k]`` indexes ``topics``; ``t_ns[k]`` is the log time [ns]; ``data[k]`` the CDR bytes.
    """

    path: Path
    format: str
    topics: tuple[RawTopic, ...]
    topic_index: NDArray[np.int64]
    t_ns: NDArray[np.int64]
    data: tuple[bytes, ...]
    damage: str | None = None

    def __len__(self) -> int:
        return len(self.data)

    def window(self, start_s: float | None = None, end_s: float | None = None) -> RawMessages:
        """The messages from ``start_s`` to ``end_s`` [s after the first message], both optional."""
        if start_s is None and end_s is None:
            return self
        rel = self.t_ns - self.t_ns[0]
        keep = np.ones(len(rel), dtype=bool)
        if start_s is not None:
            keep &= rel >= round(start_s * 1e9)
        if end_s is not None:
            keep &= rel <= round(end_s * 1e9)
        if not keep.any():
            span = rel[-1] * 1e-9
            upto = "the end" if end_s is None else f"{end_s:g} s"
            raise BagError(f"bag {self.path}: no messages from {start_s or 0:g} s to {upto} "
                           f"(the bag spans 0 to {span:.3f} s)")
        idx = np.flatnonzero(keep)
        return RawMessages(self.path, self.format, self.topics, self.topic_index[idx], self.t_ns[idx],
                           tuple(self.data[k] for k in idx), self.damage)


def read_raw(path: str | os.PathLike[str], topics: Sequence[str] | None = None) -> RawMessages:
    """All messages (or those of ``topics``, matched as in :func:`read_float_series`) as CDR bytes.

    ROS 1 messages are converted to ROS 2 CDR through rosbags' typestore. Everything is
    loaded into memory (fine for field logs of numeric topics).
    """
    c = _open(path, None if topics is None else _could_match(list(topics)))
    if c.damage:
        log.warning("bag %s is damaged, read up to the damage: %s", c.path, c.damage)
    if sum(a.count for a in c.topics.values()) == 0:
        raise BagError(f"empty bag: {c.path} holds no messages (topics: {_listing(c.topics.values())})")
    names = list(c.topics) if topics is None else list(dict.fromkeys(
        match_topic(r, list(c.topics), c.path, _listing(c.topics.values())) for r in topics))
    accs = [c.topics[n] for n in names if c.topics[n].count]
    if not accs:
        raise BagError(f"bag {c.path}: the selected topics have no messages ({_listing(c.topics[n] for n in names)})")
    raws: list[bytes] = []
    for a in accs:
        if a.extra_types:
            raise BagError(f"topic {a.name} in {c.path} carries several types: "
                           f"{', '.join(sorted({a.msgtype, *a.extra_types}))}")
        if c.cdr:
            raws.extend(a.raw)
        else:
            try:
                raws.extend(bytes(c.typestore.serialize_cdr(c.typestore.deserialize_ros1(r, a.msgtype), a.msgtype))
                            for r in a.raw)
            except Exception as err:  # noqa: BLE001 - rosbags raises several types
                raise BagError(f"topic {a.name} in {c.path}: cannot convert ROS 1 {a.msgtype} to ROS 2 ({err})") from err
    idx = np.concatenate([np.full(a.count, i, dtype=np.int64) for i, a in enumerate(accs)])
    ts = np.concatenate([np.asarray(a.t, dtype=np.int64) for a in accs])
    order = np.argsort(ts, kind="stable")
    qos = getattr(c, "qos", {})
    return RawMessages(
        path=c.path,
        format=c.format,
        topics=tuple(RawTopic(a.name, a.msgtype, qos.get(a.name, ())) for a in accs),
        topic_index=idx[order],
        t_ns=ts[order],
        data=tuple(raws[k] for k in order),
        damage=c.damage,
    )


# --------------------------------------------------------------------------- info
def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """Topics, types, counts, first/last log times of a bag (reads every message's time)."""
    c = _open(path, lambda _name: False)
    return _info(c)


def _info(c: _Contents) -> BagInfo:
    topics = tuple(
        TopicInfo(a.name, a.msgtype, a.count, a.start if a.count else 0, a.end if a.count else 0,
                  data_field_kind(a.fielddefs)[0] is not None)
        for a in sorted(c.topics.values(), key=lambda a: a.name)
    )
    return BagInfo(path=c.path, format=c.format, files=c.files, topics=topics, damage=c.damage)


def format_info(info: BagInfo) -> str:
    """Human-readable summary, in the spirit of ``ros2 bag info``."""
    lines = [
        f"Bag:          {info.path}",
        f"Format:       {info.format}",
        f"Files:        {', '.join(f.name for f in info.files)}",
        f"Duration:     {info.duration_s:.3f} s",
        f"Start:        {info.start_ns} ns",
        f"End:          {info.end_ns} ns",
        f"Messages:     {info.message_count}",
    ]
    if info.damage:
        lines.append(f"Damage:       {info.damage}")
    lines.append(f"Topics ({len(info.topics)}):")
    width = max((len(t.name) for t in info.topics), default=0)
    twidth = max((len(t.msgtype) for t in info.topics), default=0)
    for t in info.topics:
        lines.append(f"  {t.name:<{width}}  {t.msgtype:<{twidth}}  {t.count:>8} msgs  {t.rate_hz:9.3f} Hz  "
                     f"{t.duration_s:10.3f} s")
    return "\n".join(lines)


# --------------------------------------------------------------------------- repair
def repair_bag(path: str | os.PathLike[str]) -> RepairResult:
    """Make a damaged MCAP bag whole again (see :func:`drill_twin.io.bagrepair.repair_bag`)."""
    from .bagrepair import repair_bag as _repair

    return _repair(path)
