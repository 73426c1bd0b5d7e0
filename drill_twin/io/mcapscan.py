"""Tolerant sequential reading of ROS 2 MCAP files.

A recorder killed with ``kill -9`` leaves an MCAP file with no summary, no footer and
possibly a half-written last chunk. :func:`scan_mcap` walks the records in file order
(the MCAP spec's record layout; chunks decompressed with zstandard/lz4 as the ``mcap``
library does, chunk CRCs checked) and stops at the first damage, keeping every message
before it and saying where it stopped. It walks the memory-mapped file once with
bounds-checked slicing, which makes it faster than a record-object reader; only message
times and payload bytes of the channels asked for are kept. No rclpy here.
"""

from __future__ import annotations

import mmap
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import BagError

__all__ = ["MCAP_MAGIC", "McapChannel", "McapScan", "scan_mcap"]

MCAP_MAGIC = b"\x89MCAP0\r\n"
_MAX_CHUNK = 1 << 30  # refuse to inflate a (corrupt) chunk that claims more than 1 GiB

_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_DATA_END = 0x0F

_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc


class _Damage(Exception):
    """Internal: the file is damaged here."""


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


@dataclass
class ChannelData:
    """Messages of one channel: count, first/last log time [ns], and (if kept) times and payloads."""

    count: int = 0
    start: int = 2**63 - 1
    end: int = 0
    times: list[int] = field(default_factory=list)
    data: list[bytes] = field(default_factory=list)


@dataclass(frozen=True)
class McapScan:
    """What a scan found. ``damage`` is None for an intact, closed file."""

    path: Path
    profile: str
    channels: dict[int, McapChannel]
    messages: dict[int, ChannelData]
    damage: str | None

    @property
    def message_count(self) -> int:
        return sum(m.count for m in self.messages.values())


def _str(buf: memoryview, pos: int, end: int) -> tuple[str, int]:
    if pos + 4 > end:
        raise _Damage("string length beyond its record")
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > end:
        raise _Damage("string beyond its record")
    return bytes(buf[pos : pos + n]).decode("utf-8"), pos + n


def _bytes(buf: memoryview, pos: int, end: int, width: struct.Struct = _U32) -> tuple[bytes, int]:
    if pos + width.size > end:
        raise _Damage("byte-array length beyond its record")
    (n,) = width.unpack_from(buf, pos)
    pos += width.size
    if pos + n > end:
        raise _Damage("byte array beyond its record")
    return bytes(buf[pos : pos + n]), pos + n


def _inflate(compression: str, data: bytes, size: int) -> bytes:
    if size > _MAX_CHUNK:
        raise _Damage(f"chunk claims {size} bytes uncompressed")
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise _Damage(f"unsupported chunk compression {compression!r}")


class _Scanner:
    def __init__(self, keep: Callable[[McapChannel], bool] | None) -> None:
        self.keep = keep
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.channels: dict[int, McapChannel] = {}
        self.messages: dict[int, ChannelData] = {}
        self.kept: dict[int, bool] = {}
        self.profile: str | None = None
        self.footer = False

    def records(self, buf: memoryview, pos: int, end: int, top: bool) -> int:
        """Parse records in buf[pos:end]; returns where it stopped (raises _Damage with the position)."""
        unpack_rec, unpack_msg = _REC.unpack_from, _MSG.unpack_from
        messages, kept = self.messages, self.kept
        while pos < end:
            if pos + 9 > end:
                raise _Damage("a record header is cut off")
            op, length = unpack_rec(buf, pos)
            body = pos + 9
            rend = body + length
            if rend > end:
                raise _Damage(f"record (opcode 0x{op:02x}) of {length} bytes is cut off")
            if op == _OP_MESSAGE:
                if length < 22:
                    raise _Damage(f"message record of {length} bytes")
                cid, _seq, log_time, _pub = unpack_msg(buf, body)
                md = messages.get(cid)
                if md is None:
                    raise _Damage(f"message on unknown channel {cid}")
                if log_time >= 2**63:
                    raise _Damage(f"message with an out-of-range log time {log_time}")
                md.count += 1
                if log_time < md.start:
                    md.start = log_time
                if log_time > md.end:
                    md.end = log_time
                if kept[cid]:
                    md.times.append(log_time)
                    md.data.append(bytes(buf[body + 22 : rend]))
            elif op == _OP_CHUNK:
                if not top:
                    raise _Damage("nested chunk")
                if length < 28 + 4 + 8:
                    raise _Damage(f"chunk record of {length} bytes")
                _s, _e, usize, crc = _CHUNK.unpack_from(buf, body)
                comp, p = _str(buf, body + 28, rend)
                data, p = _bytes(buf, p, rend, _U64)
                inner = _inflate(comp, data, usize)
                if len(inner) != usize:
                    raise _Damage(f"chunk inflates to {len(inner)} bytes, not {usize}")
                if crc and zlib.crc32(inner) != crc:
                    raise _Damage("chunk CRC mismatch")
                try:
                    self.records(memoryview(inner), 0, len(inner), False)
                except _Damage as err:
                    raise _Damage(f"inside a chunk: {err}") from None
            elif op == _OP_CHANNEL:
                self._channel(buf, body, rend)
            elif op == _OP_SCHEMA:
                if length < 2:
                    raise _Damage("schema record too short")
                (sid,) = _U16.unpack_from(buf, body)
                name, p = _str(buf, body + 2, rend)
                enc, p = _str(buf, p, rend)
                data, p = _bytes(buf, p, rend)
                self.schemas.setdefault(sid, (name, enc, data.decode("utf-8", "replace")))
            elif op == _OP_HEADER:
                if self.profile is None:
                    self.profile, _ = _str(buf, body, rend)
            elif op == _OP_FOOTER:
                self.footer = True
                return rend
            pos = rend
        return pos

    def _channel(self, buf: memoryview, body: int, rend: int) -> None:
        if rend - body < 4:
            raise _Damage("channel record too short")
        cid, sid = struct.unpack_from("<HH", buf, body)
        topic, p = _str(buf, body + 4, rend)
        menc, p = _str(buf, p, rend)
        if p + 4 > rend:
            raise _Damage("channel metadata cut off")
        (mlen,) = _U32.unpack_from(buf, p)
        p += 4
        mend = p + mlen
        if mend > rend:
            raise _Damage("channel metadata beyond its record")
        meta: dict[str, str] = {}
        while p < mend:
            k, p = _str(buf, p, mend)
            v, p = _str(buf, p, mend)
            meta[k] = v
        if cid in self.channels:
            return
        name, senc, text = self.schemas.get(sid, ("", "", ""))
        ch = McapChannel(cid, topic, name, menc, senc, text, meta)
        self.channels[cid] = ch
        self.messages[cid] = ChannelData()
        self.kept[cid] = bool(self.keep is None or self.keep(ch))


def scan_mcap(path: Path, keep: Callable[[McapChannel], bool] | None = None) -> McapScan:
    """Read ``path`` up to its end or its first damage.

    ``keep(channel)`` says whether to keep the times and payloads of a channel's messages
    (default: all); counts and first/last times are always collected.
    Raises :class:`BagError` when the file is not an MCAP file at all (bad magic, no
    header). A file damaged later (truncated, corrupt chunk, no footer) is read up to the
    damage, described in ``McapScan.damage``.
    """
    try:
        fh = open(path, "rb")  # noqa: SIM115 - closed below
    except OSError as err:
        raise BagError(f"cannot open {path}: {err.strerror}") from err
    with fh:
        if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagError(f"not an MCAP file: {path} (bad magic bytes)")
        try:  # mapped, not read: a big bag costs no memory beyond what is kept
            mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError) as err:
            raise BagError(f"cannot map {path}: {err}") from err
        size = len(mm)
        sc = _Scanner(keep)
        damage: str | None = None
        buf = memoryview(mm)
        try:
            stop = sc.records(buf, len(MCAP_MAGIC), size, True)
            if sc.footer and mm[stop : stop + len(MCAP_MAGIC)] != MCAP_MAGIC:
                damage = "the closing magic after the footer is missing or damaged (data before it is intact)"
        except _Damage as err:
            damage = f"stopped at damage: {err}"
        except Exception as err:  # noqa: BLE001 - struct/unicode/decompressor errors: any is damage
            damage = f"stopped at damage: {type(err).__name__}: {err}"
        finally:
            buf.release()
            mm.close()
    if sc.profile is None:
        raise BagError(f"not a readable MCAP file: {path} (no header record)")
    if damage is None and not sc.footer:
        damage = f"file ends at byte {size} without a footer: its writer did not close it"
    elif damage is not None and not sc.footer:
        damage += " (the file has no footer: its writer did not close it)"
    return McapScan(path=Path(path), profile=sc.profile, channels=sc.channels, messages=sc.messages, damage=damage)

