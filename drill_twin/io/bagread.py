"""Reading numeric series, raw messages and summaries from any bag :mod:`.bagformats` reads.

Times are int64 nanoseconds: the *log* (receive) time the bag stores for each message,
in the order the storage yields them (not re-sorted, so a log whose time goes backwards
stays visible). Values are raw: no unit conversion. No rclpy here.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence

import numpy as np

from ..errors import BagError
from .bagformats import open_bag
from .bagmodel import BagContents, BagInfo, FloatSeries, RawMessages, RawTopic, TopicData, TopicInfo, could_match, \
    listing, match_topic
from .numeric import data_field_kind, decode_scalar_only

__all__ = ["read_float_series", "read_raw", "bag_info", "format_info"]

log = logging.getLogger(__name__)


def _report(c: BagContents) -> None:
    if c.damage:
        log.warning("warning: bag %s is damaged, read up to the damage: %s", c.path, c.damage)
    for w in c.warnings:
        log.warning("warning: bag %s: %s", c.path, w)


def _decodable(acc: TopicData, c: BagContents) -> None:
    if acc.extra_types:
        raise BagError(f"topic {acc.name} in {c.path} carries several types: "
                       f"{', '.join(sorted({acc.msgtype, *acc.extra_types}))}")
    if acc.encoding != ("cdr" if c.cdr else "ros1"):
        raise BagError(f"topic {acc.name} in {c.path} has message encoding {acc.encoding!r}, which is not CDR "
                       f"(ROS 2 bags store cdr); drill_twin cannot decode it")


def read_float_series(path: str | os.PathLike[str], topics: Sequence[str] | None = None) -> dict[str, FloatSeries]:
    """Read numeric ``data`` topics of a bag into :class:`FloatSeries`, keyed by the requested names.

    ``topics=None`` reads every topic whose type has a numeric ``data`` field (keyed by
    the bag's topic names). Raises :class:`BagError`: missing file, not a bag, empty bag,
    topic absent (the message lists what is there, with types), wrong type (no numeric
    ``data`` field), a topic with no messages, undecodable messages, an encoding that is
    not CDR. A damaged bag (no metadata.yaml, truncated MCAP) is read up to the damage and
    the damage logged as a warning (:func:`bag_info` reports it in ``BagInfo.damage``).
    """
    if isinstance(topics, str):
        topics = [topics]
    c = open_bag(path, None if topics is None else could_match(list(topics)))
    _report(c)
    if sum(a.count for a in c.topics.values()) == 0:
        raise BagError(f"empty bag: {c.path} holds no messages (topics: {listing(c.topics.values())})")
    if topics is None:
        wanted = {a.name: a.name for a in c.topics.values() if _numeric(a, c) and a.count}
        if not wanted:
            raise BagError(f"bag {c.path} has no topic with a numeric 'data' field; it has: {listing(c.topics.values())}")
    else:
        names = list(c.topics)
        wanted = {r: match_topic(r, names, c.path, listing(c.topics.values())) for r in topics}
    return {req: _series(c, c.topics[name]) for req, name in wanted.items()}


def _numeric(a: TopicData, c: BagContents) -> bool:
    return data_field_kind(a.fielddefs)[0] is not None and a.encoding == ("cdr" if c.cdr else "ros1")


def _numeric_listing(c: BagContents) -> str:
    num = [a for a in c.topics.values() if _numeric(a, c)]
    return listing(num) if num else "none"


def _series(c: BagContents, acc: TopicData) -> FloatSeries:
    _decodable(acc, c)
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


def read_raw(path: str | os.PathLike[str], topics: Sequence[str] | None = None) -> RawMessages:
    """All messages (or those of ``topics``, matched as in :func:`read_float_series`) as CDR bytes.

    ROS 1 messages are converted to ROS 2 CDR through rosbags' typestore. Everything is
    loaded into memory (fine for field logs of numeric topics).
    """
    c = open_bag(path, None if topics is None else could_match(list(topics)))
    _report(c)
    if sum(a.count for a in c.topics.values()) == 0:
        raise BagError(f"empty bag: {c.path} holds no messages (topics: {listing(c.topics.values())})")
    names = list(c.topics) if topics is None else list(dict.fromkeys(
        match_topic(r, list(c.topics), c.path, listing(c.topics.values())) for r in topics))
    accs = [c.topics[n] for n in names if c.topics[n].count]
    if not accs:
        raise BagError(f"bag {c.path}: the selected topics have no messages ({listing(c.topics[n] for n in names)})")
    raws: list[bytes] = []
    for a in accs:
        _decodable(a, c)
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
    return RawMessages(
        path=c.path,
        format=c.format,
        topics=tuple(RawTopic(a.name, a.msgtype, c.qos.get(a.name, ())) for a in accs),
        topic_index=idx[order],
        t_ns=ts[order],
        data=tuple(raws[k] for k in order),
        damage=c.damage,
    )


def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """Topics, types, counts, first/last log times of a bag (reads every message's time)."""
    c = open_bag(path, lambda _name: False)
    topics = tuple(
        TopicInfo(a.name, a.msgtype, a.count, a.start if a.count else 0, a.end if a.count else 0, _numeric(a, c))
        for a in sorted(c.topics.values(), key=lambda a: a.name)
    )
    return BagInfo(path=c.path, format=c.format, files=c.files, topics=topics, damage=c.damage,
                   warnings=tuple(c.warnings))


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
    for w in info.warnings:
        lines.append(f"Warning:      {w}")
    lines.append(f"Topics ({len(info.topics)}):")
    width = max((len(t.name) for t in info.topics), default=0)
    twidth = max((len(t.msgtype) for t in info.topics), default=0)
    from .units import topic_units

    units = topic_units(info.path)  # what `bag import` recorded from the field log
    for t in info.topics:
        unit = f"  [{units[t.name]}]" if t.name in units else ""
        lines.append(f"  {t.name:<{width}}  {t.msgtype:<{twidth}}  {t.count:>8} msgs  {t.rate_hz:9.3f} Hz  "
                     f"{t.duration_s:10.3f} s{unit}")
    return "\n".join(lines)
