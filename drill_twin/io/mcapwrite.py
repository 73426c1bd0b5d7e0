"""Streaming ROS 2 MCAP writing with bounded loss, and the rosbag2 bag directory around it.

:class:`McapStreamWriter` wraps the ``mcap`` library's Writer (profile ``ros2``, schemas
``ros2msg``, CDR channels, like rosbag2's MCAP plugin). :meth:`McapStreamWriter.flush`
closes the current chunk and flushes the file, so after ``kill -9`` everything up to the
last flush is on disk as complete chunks. :class:`BagDirWriter` is a rosbag2 bag (one
``.mcap`` plus ``metadata.yaml`` written on close). No rclpy here.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

from ..errors import BagError
from .rosbag2meta import TopicRecord, qos_to_text, write_metadata

__all__ = ["McapStreamWriter", "BagDirWriter", "msgdef_for"]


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


class McapStreamWriter:
    """A ROS 2 MCAP file written message by message; ``flush()`` bounds what a crash loses."""

    def __init__(self, path: Path, *, chunk_size: int = 256 * 1024, compression: str = "none") -> None:
        self.path = Path(path)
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
        cid = self._w.register_channel(topic, "cdr", self._schemas[msgtype], {"offered_qos_profiles": qos_to_text(qos)})
        self.stats[cid] = _Stat(topic, msgtype, type_hash, tuple(qos))
        return cid

    def write(self, channel_id: int, log_time_ns: int, data: bytes, publish_time_ns: int | None = None) -> None:
        """Append one serialized message; times are int nanoseconds."""
        st = self.stats[channel_id]
        t = int(log_time_ns)
        self._w.add_message(channel_id, t, bytes(data), int(publish_time_ns if publish_time_ns is not None else t), st.count)
        st.count += 1
        st.start = min(st.start, t)
        st.end = max(st.end, t)

    def flush(self) -> None:
        """Close the current chunk and push it to the OS (survives the process being killed)."""
        self._w.flush()
        self._fh.flush()

    def close(self) -> None:
        """Write summary and footer, close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._w.finish()
        finally:
            self._fh.close()

    @property
    def message_count(self) -> int:
        return sum(s.count for s in self.stats.values())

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
                                      compression=self.compression)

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

    def flush(self) -> None:
        self._mcap.flush()

    @property
    def message_count(self) -> int:
        return self._mcap.message_count

    def close(self) -> Path:
        """Finish the MCAP file and write metadata.yaml; returns the bag directory."""
        self._mcap.close()
        start, end = self._mcap.span()
        topics = [TopicRecord(s.topic, s.msgtype, s.count, s.type_hash, offered_qos_profiles=s.qos)
                  for s in self._mcap.stats.values()]
        write_metadata(self.out, [(self._mcap.path.name, start, end, self._mcap.message_count)], topics)
        try:
            fd = os.open(self.out, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError:
            pass
        return self.out
