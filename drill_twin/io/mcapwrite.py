"""Streaming ROS 2 MCAP writing with bounded loss, and the rosbag2 bag directory around it.

:class:`McapStreamWriter` wraps the ``mcap`` library's Writer (profile ``ros2``, schemas
``ros2msg``, CDR channels, like rosbag2's MCAP plugin: each channel's metadata has
``offered_qos_profiles`` and ``topic_type_hash``, and the file closes with a ``rosbag2``
metadata record holding ``serialized_metadata`` and ``ROS_DISTRO``, so rosbag2 reading a
bare ``.mcap`` keeps the type hashes). :meth:`McapStreamWriter.flush`
closes the current chunk and flushes the file, so after ``kill -9`` everything up to the
last flush is on disk as complete chunks. :class:`BagDirWriter` is a rosbag2 bag (one
``.mcap`` plus ``metadata.yaml`` written on close). No rclpy here.

Order: records go to the file in log-time order across topics (what
``mcap doctor --strict-message-order`` checks). With ``reorder=True`` (the recorder's
:class:`BagDirWriter`) messages are held and sorted by log time; ``flush(hold_from_ns=T)``
writes those before ``T`` and keeps the rest, for a caller (the recorder) that still
expects messages stamped at ``T`` or later. A message that arrives older than what is
already written cannot be placed in order: it is written and counted in ``late``.
"""

from __future__ import annotations

import heapq
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

from ..errors import BagError
from .rosbag2meta import TopicRecord, metadata_info, qos_to_text, serialize_metadata, write_metadata

__all__ = ["McapStreamWriter", "BagDirWriter", "msgdef_for", "ROS_DISTRO"]

#: The distribution our bags say they were written with (rosbag2's ``ros_distro`` / ``ROS_DISTRO``).
ROS_DISTRO = "kilted"


def msgdef_for(msgtype: str) -> tuple[str, str]:
    """(ros2msg definition text, RIHS01 hash) of a type known to rosbags' Kilted typestore.

    Raises BagError when the type is unknown.
    """
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    try:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
        return text, store.hash_rihs01(msgtype)
    except Exception as err:  # noqa: BLE001 - rosbags raises several types for unknown types
        raise BagError(f"message type {msgtype!r} is unknown to the rosbags Kilted typestore") from err


@dataclass
class _Stat:
    topic: str
    msgtype: str
    type_hash: str
    qos: tuple[dict[str, Any], ...]
    count: int = 0
    start: int = 2**63 - 1
    end: int = 0
    written: int = 0  # sequence number of the next message written


class McapStreamWriter:
    """A ROS 2 MCAP file written message by message; ``flush()`` bounds what a crash loses."""

    #: With ``reorder``, at most this many messages are held; more are written (memory bound).
    MAX_HELD = 1_000_000

    def __init__(self, path: Path, *, chunk_size: int = 256 * 1024, compression: str = "none",
                 reorder: bool = False, custom_data: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        self.custom_data = dict(custom_data or {})  # rosbag2's custom_data, in the closing rosbag2 record
        self.reorder = bool(reorder)
        self._held: list[tuple[int, int, int, bytes, int]] = []  # heap of (t, arrival, channel, data, publish t)
        self._arrival = 0
        self._last_t = -1  # log time of the last message written
        self.late = 0  # messages written after a later one (arrived too late to be placed in order)
        try:
            self._fh = open(self.path, "xb")  # noqa: SIM115 - closed in close()
        except OSError as err:
            raise BagError(f"cannot create {self.path}: {err.strerror}") from err
        comp = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD}.get(compression)
        if comp is None:
            raise BagError(f"unknown MCAP compression {compression!r} (use none or zstd)")
        self._w = Writer(self._fh, chunk_size=chunk_size, compression=comp)
        self._w.start(profile="ros2", library="drill_twin")
        self._schemas: dict[str, int] = {}
        self.stats: dict[int, _Stat] = {}
        self._closed = False

    def add_channel(
        self,
        topic: str,
        msgtype: str,
        *,
        schema_text: str | None = None,
        schema_encoding: str = "ros2msg",
        type_hash: str | None = None,
        qos: Sequence[dict[str, Any]] = (),
    ) -> int:
        """Register ``topic`` of ``msgtype``; the schema comes from rosbags when not given."""
        if schema_text is None or type_hash is None:
            text, digest = msgdef_for(msgtype)
            schema_text = text if schema_text is None else schema_text
            type_hash = digest if type_hash is None else type_hash
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._w.register_schema(msgtype, schema_encoding, schema_text.encode())
        cid = self._w.register_channel(topic, "cdr", self._schemas[msgtype],
                                       {"offered_qos_profiles": qos_to_text(qos), "topic_type_hash": type_hash})
        self.stats[cid] = _Stat(topic, msgtype, type_hash, tuple(qos))
        return cid

    def write(self, channel_id: int, log_time_ns: int, data: bytes, publish_time_ns: int | None = None) -> None:
        """Append one serialized message; times are int nanoseconds."""
        st = self.stats[channel_id]
        t = int(log_time_ns)
        if not 0 <= t < 2**63:
            raise BagError(f"log time {t} ns is outside [0, 2^63) (topic {st.topic})")
        pub = int(publish_time_ns if publish_time_ns is not None else t)
        st.count += 1
        st.start = min(st.start, t)
        st.end = max(st.end, t)
        if self.reorder:
            heapq.heappush(self._held, (t, self._arrival, channel_id, bytes(data), pub))
            self._arrival += 1
            if len(self._held) > self.MAX_HELD:
                self._emit(heapq.heappop(self._held))
        else:
            self._emit((t, 0, channel_id, bytes(data), pub))

    def _emit(self, rec: tuple[int, int, int, bytes, int]) -> None:
        t, _a, cid, data, pub = rec
        if t < self._last_t:
            self.late += 1
        else:
            self._last_t = t
        st = self.stats[cid]
        self._w.add_message(cid, t, data, pub, st.written)
        st.written += 1

    def _release(self, hold_from_ns: int | None) -> None:
        held = self._held
        while held and (hold_from_ns is None or held[0][0] < hold_from_ns):
            self._emit(heapq.heappop(held))

    def flush(self, hold_from_ns: int | None = None) -> None:
        """Write the held messages (those before ``hold_from_ns`` only, when given), close the
        current chunk and push it to the OS (survives the process being killed)."""
        self._release(hold_from_ns)
        self._w.flush()
        self._fh.flush()

    @property
    def held(self) -> int:
        """Messages accepted but not yet in the file (``reorder`` only)."""
        return len(self._held)

    def close(self) -> None:
        """Write every held message, the summary and the footer; close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._release(None)
            self._w.add_metadata("rosbag2", {"serialized_metadata": serialize_metadata(self.bag_metadata()),
                                             "ROS_DISTRO": ROS_DISTRO})
            self._w.finish()
        finally:
            self._fh.close()

    @property
    def message_count(self) -> int:
        return sum(s.count for s in self.stats.values())

    def topic_records(self) -> list[TopicRecord]:
        """The topics as metadata.yaml lists them."""
        return [TopicRecord(s.topic, s.msgtype, s.count, s.type_hash, offered_qos_profiles=s.qos)
                for s in self.stats.values()]

    def bag_metadata(self) -> dict[str, Any]:
        """This file's rosbag2 metadata (what ``metadata.yaml`` and the ``rosbag2`` record hold)."""
        start, end = self.span()
        return metadata_info([(self.path.name, start, end, self.message_count)], self.topic_records(),
                             ros_distro=ROS_DISTRO, custom_data=self.custom_data or None)

    def span(self) -> tuple[int, int]:
        """(first, last) log time [ns] over all channels; (0, 0) when empty."""
        used = [s for s in self.stats.values() if s.count]
        if not used:
            return 0, 0
        return min(s.start for s in used), max(s.end for s in used)


@dataclass
class BagDirWriter:
    """A rosbag2 bag directory (version 9, MCAP storage) written as a stream.

    ``out`` must not exist. Messages go to ``out/<name>_0.mcap``; ``close()`` writes the
    MCAP summary and ``metadata.yaml``. Until then the directory holds only the MCAP file,
    which :func:`drill_twin.io.bags.repair_bag` turns back into a complete bag.
    """

    out: Path
    chunk_size: int = 256 * 1024
    compression: str = "none"
    reorder: bool = True
    _mcap: McapStreamWriter = field(init=False, repr=False)
    _topics: dict[str, int] = field(init=False, default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        if self.out.exists():
            raise BagError(f"{self.out} exists already; choose a new --out directory")
        try:
            self.out.mkdir(parents=True)
        except OSError as err:
            raise BagError(f"cannot create bag directory {self.out}: {err.strerror}") from err
        self._mcap = McapStreamWriter(self.out / f"{self.out.name}_0.mcap", chunk_size=self.chunk_size,
                                      compression=self.compression, reorder=self.reorder)

    @property
    def mcap_path(self) -> Path:
        return self._mcap.path

    def add_topic(self, topic: str, msgtype: str, *, schema_text: str | None = None, type_hash: str | None = None,
                  qos: Sequence[dict[str, Any]] = ()) -> int:
        """Register a topic once; returns its channel id."""
        if topic in self._topics:
            return self._topics[topic]
        cid = self._mcap.add_channel(topic, msgtype, schema_text=schema_text, type_hash=type_hash, qos=qos)
        self._topics[topic] = cid
        return cid

    def write(self, channel_id: int, log_time_ns: int, data: bytes) -> None:
        self._mcap.write(channel_id, log_time_ns, data)

    def flush(self, hold_from_ns: int | None = None) -> None:
        """See :meth:`McapStreamWriter.flush`."""
        self._mcap.flush(hold_from_ns)

    @property
    def message_count(self) -> int:
        return self._mcap.message_count

    @property
    def late(self) -> int:
        """Messages that arrived too late to be written in log-time order."""
        return self._mcap.late

    def close(self) -> Path:
        """Finish the MCAP file and write metadata.yaml; returns the bag directory."""
        self._mcap.close()
        start, end = self._mcap.span()
        write_metadata(self.out, [(self._mcap.path.name, start, end, self._mcap.message_count)],
                       self._mcap.topic_records(), ros_distro=ROS_DISTRO)
        try:
            fd = os.open(self.out, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError:
            pass
        return self.out
