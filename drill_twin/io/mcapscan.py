"""Tolerant sequential reading of ROS 2 MCAP files, with the ``mcap`` library.

A recorder killed with ``kill -9`` leaves an MCAP file with no summary, no footer and
possibly a half-written last chunk. :func:`scan_mcap` reads records in file order and
stops at the first damage, keeping everything before it and saying where it stopped.
No rclpy here.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import EndOfFile
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader

from ..errors import BagError

__all__ = ["MCAP_MAGIC", "McapChannel", "McapScan", "scan_mcap"]

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class McapChannel:
    """One MCAP channel with its schema (``schema_encoding`` ``ros2msg``/``ros2idl``, or '')."""

    id: int
    topic: str
    msgtype: str
    message_encoding: str
    schema_encoding: str
    schema_text: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class McapScan:
    """What a scan found. ``damage`` is None for an intact, closed file."""

    path: Path
    profile: str
    channels: dict[int, McapChannel]
    message_count: int
    damage: str | None


def scan_mcap(path: Path, on_message: Callable[[McapChannel, int, bytes], None] | None = None) -> McapScan:
    """Read ``path`` record by record; call ``on_message(channel, log_time_ns, data)`` per message.

    Raises :class:`BagError` when the file is not an MCAP file at all (bad magic or no header).
    A file damaged later (truncated, corrupt chunk, no footer) is read up to the damage and
    the damage is described in ``McapScan.damage``.
    """
    try:
        size = os.path.getsize(path)
        fh = open(path, "rb")  # noqa: SIM115 - closed below
    except OSError as err:
        raise BagError(f"cannot open {path}: {err.strerror}") from err
    with fh:
        magic = fh.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            raise BagError(f"not an MCAP file: {path} (bad magic bytes)")
        fh.seek(0)
        # a record can never be larger than the file: bounds allocations on corrupt lengths
        reader = StreamReader(fh, validate_crcs=True, record_size_limit=max(size, 64))
        schemas: dict[int, Schema] = {}
        channels: dict[int, McapChannel] = {}
        profile: str | None = None
        count = 0
        damage: str | None = None
        footer = False
        try:
            for rec in reader.records:
                if isinstance(rec, Message):
                    chan = channels.get(rec.channel_id)
                    if chan is None:
                        damage = f"message on unknown channel {rec.channel_id} at byte {fh.tell()}"
                        break
                    if not 0 <= rec.log_time < 2**63:
                        damage = f"message with an out-of-range log time {rec.log_time} at byte {fh.tell()}"
                        break
                    count += 1
                    if on_message is not None:
                        on_message(chan, rec.log_time, rec.data)
                elif isinstance(rec, Channel):
                    if rec.id not in channels:
                        sch = schemas.get(rec.schema_id)
                        channels[rec.id] = McapChannel(
                            id=rec.id,
                            topic=rec.topic,
                            msgtype=sch.name if sch else "",
                            message_encoding=rec.message_encoding,
                            schema_encoding=sch.encoding if sch else "",
                            schema_text=sch.data.decode("utf-8", "replace") if sch else "",
                            metadata=dict(rec.metadata),
                        )
                elif isinstance(rec, Schema):
                    schemas.setdefault(rec.id, rec)
                elif isinstance(rec, Footer):
                    footer = True
                elif profile is None and hasattr(rec, "profile"):
                    profile = rec.profile
        except EndOfFile:
            damage = f"file ends at byte {size} without a footer: its writer did not close it (a partial last record, if any, is lost)"
        except Exception as err:  # noqa: BLE001 - any damage ends the scan, keeping what was read
            damage = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
            damage = f"stopped at damage near byte {fh.tell()} of {size} ({damage})"
        if profile is None:
            raise BagError(f"not a readable MCAP file: {path} (no header record)")
        if damage is None and not footer:
            damage = f"file ends at byte {size} without a footer (writer did not close it)"
    return McapScan(path=Path(path), profile=profile, channels=channels, message_count=count, damage=damage)
