"""Tolerant sequential reading of ROS 2 MCAP files.

A recorder killed with ``kill -9`` leaves an MCAP file with no summary, no footer and
possibly a half-written last chunk. :func:`scan_mcap` walks the records in file order
(the MCAP spec's record layout; chunks decompressed with zstandard/lz4 as the ``mcap``
library does, every frame of a chunk, chunk CRCs checked) and stops at the first damage,
keeping every message before it and saying where it stopped. When the file is closed
(footer and summary intact), a damaged chunk is skipped by the summary's chunk index
instead: only that chunk's messages are lost, and the scan says how many. It walks the memory-mapped file once with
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
_OP_CHUNK_INDEX, _OP_STATISTICS, _OP_DATA_END = 0x08, 0x0B, 0x0F
_DATA_OPS = frozenset({0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x09, 0x0A, 0x0B, 0x0C, 0x0D, 0x0E, 0x0F})
_FOOTER_LEN = 9 + 20  # opcode + length + (summary start, summary offset start, summary crc)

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
    closed: bool = False  # footer, summary (if any) and closing magic intact: the writer closed the file
    skipped_chunks: tuple[int, ...] = ()  # byte offsets of damaged chunks skipped by the chunk index
    expected_count: int | None = None  # message count of the summary's statistics, when there is one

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

        dec = zstandard.ZstdDecompressor()
        whole = dec.decompress(data, max_output_size=size)  # the first frame: usually the whole chunk
        return whole if len(whole) == size else _frames(dec.decompressobj, data, size)
    if compression == "lz4":
        import lz4.frame

        whole = lz4.frame.decompress(data)
        return whole if len(whole) == size else _frames(lz4.frame.LZ4FrameDecompressor, data, size)
    raise _Damage(f"unsupported chunk compression {compression!r}")


def _frames(make: Callable[[], object], data: bytes, size: int) -> bytes:
    """Every frame of a compressed chunk, concatenated (a chunk may hold several)."""
    out: list[bytes] = []
    total = 0
    rest = data
    while rest:
        dec = make()
        out.append(dec.decompress(rest))  # type: ignore[attr-defined]
        total += len(out[-1])
        if total > size:
            raise _Damage(f"chunk inflates beyond its stated {size} bytes")
        if not getattr(dec, "eof", True):
            raise _Damage("the last compressed frame of a chunk is cut off")
        rest = dec.unused_data  # type: ignore[attr-defined]
    return b"".join(out)


class _Scanner:
    def __init__(self, keep: Callable[[McapChannel], bool] | None) -> None:
        self.keep = keep
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.channels: dict[int, McapChannel] = {}
        self.messages: dict[int, ChannelData] = {}
        self.kept: dict[int, bool] = {}
        self.profile: str | None = None
        self.footer = False
        self.summary = False  # reading the summary section (chunk indexes, statistics)
        self.chunk_starts: list[int] = []  # from the summary's chunk indexes
        self.expected: int | None = None  # statistics' message count
        self.skipped: list[tuple[int, str]] = []  # damaged chunks skipped: (offset, reason)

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
            if rend > end or (top and not self.summary and self.chunk_starts and op not in _DATA_OPS):
                nxt = self._next_chunk(pos) if top and not self.summary else None
                if nxt is None:
                    raise _Damage(f"record (opcode 0x{op:02x}) of {length} bytes is cut off" if rend > end
                                  else f"unknown record (opcode 0x{op:02x})")
                self.skipped.append((pos, f"a damaged record header (opcode 0x{op:02x}, {length} bytes)"))
                pos = nxt
                continue
            if self.summary and op in (_OP_MESSAGE, _OP_CHUNK):
                pos = rend  # the summary section holds no messages: a record claiming so is ignored
                continue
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
                snapshot = {c: (m.count, m.start, m.end, len(m.times)) for c, m in messages.items()}
                try:
                    self._chunk(buf, body, rend, length)
                except Exception as err:  # noqa: BLE001 - decompressor/struct/unicode errors are damage too
                    nxt = self._next_chunk(pos)
                    if nxt is None:
                        raise _Damage(str(err) if isinstance(err, _Damage) else f"{type(err).__name__}: {err}") from None
                    for c, (n, a, b, k) in snapshot.items():  # forget what the damaged chunk gave
                        m = messages[c]
                        m.count, m.start, m.end = n, a, b
                        del m.times[k:], m.data[k:]
                    for c in [c for c in messages if c not in snapshot]:
                        messages[c] = ChannelData()
                    self.skipped.append((pos, str(err) if isinstance(err, _Damage) else type(err).__name__))
                    pos = nxt
                    continue
            elif op == _OP_CHUNK_INDEX and self.summary:
                if length >= 32:
                    (start_offset,) = _U64.unpack_from(buf, body + 16)
                    self.chunk_starts.append(int(start_offset))
            elif op == _OP_STATISTICS and self.summary:
                if length >= 8:
                    (self.expected,) = _U64.unpack_from(buf, body)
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

    def _chunk(self, buf: memoryview, body: int, rend: int, length: int) -> None:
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

    def _next_chunk(self, pos: int) -> int | None:
        """Where the chunk after the one at ``pos`` starts (summary chunk index), or None."""
        later = [c for c in self.chunk_starts if c > pos]
        return min(later) if later else None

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


def _read_summary(sc: _Scanner, mm: mmap.mmap, buf: memoryview, size: int) -> bool:
    """Read the footer and the summary section into ``sc`` (channels, chunk indexes,
    statistics); True when the file ends in an intact footer and closing magic."""
    foot = size - len(MCAP_MAGIC) - _FOOTER_LEN
    if foot < len(MCAP_MAGIC) or mm[size - len(MCAP_MAGIC):] != MCAP_MAGIC:
        return False
    op, length = _REC.unpack_from(buf, foot)
    if op != _OP_FOOTER or length != 20:
        return False
    summary_start, _offsets, crc = struct.unpack_from("<QQI", buf, foot + 9)
    if summary_start == 0:
        return True
    if not len(MCAP_MAGIC) <= summary_start < foot:
        return True  # a footer pointing nowhere: closed, but no usable summary
    if crc and zlib.crc32(buf[summary_start : foot + 9 + 16]) != crc:
        return True  # summary damaged: scan without it
    sc.summary = True
    try:
        sc.records(buf, summary_start, foot, True)
    except (_Damage, struct.error, UnicodeDecodeError):
        sc.chunk_starts.clear()
        sc.expected = None
    finally:
        sc.summary = False
    sc.chunk_starts.sort()
    return True


def scan_mcap(path: Path, keep: Callable[[McapChannel], bool] | None = None) -> McapScan:
    """Read ``path`` up to its end or its first damage.

    ``keep(channel)`` says whether to keep the times and payloads of a channel's messages
    (default: all); counts and first/last times are always collected.
    Raises :class:`BagError` when the file is not an MCAP file at all (bad magic, no
    header). A file damaged later (truncated, corrupt chunk, no footer) is read up to the
    damage, described in ``McapScan.damage``; in a closed file (footer and summary
    intact) a damaged chunk is skipped and the reading goes on at the next chunk.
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
            closed = _read_summary(sc, mm, buf, size)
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
    count = sum(m.count for m in sc.messages.values())
    notes: list[str] = []
    if sc.skipped:
        where = ", ".join(f"byte {off} ({why})" for off, why in sc.skipped[:3]) + (" ..." if len(sc.skipped) > 3 else "")
        n_chunks = len(sc.chunk_starts)
        notes.append(f"{len(sc.skipped)} damaged chunk(s) of {n_chunks} skipped by the summary's chunk index "
                     f"(at {where})")
    if sc.expected is not None and count != sc.expected and (sc.skipped or damage is None):
        notes.append(f"read {count} of the {sc.expected} messages the summary counts "
                     f"({sc.expected - count} lost)")
    if notes:
        damage = "; ".join(([damage] if damage else []) + notes)
    if damage is None and not closed:
        damage = f"file ends at byte {size} without a footer: its writer did not close it"
    elif damage is not None and not closed:
        damage += " (the file has no footer: its writer did not close it)"
    elif damage is not None:
        damage += " (footer and summary intact)"
    return McapScan(path=Path(path), profile=sc.profile, channels=sc.channels, messages=sc.messages, damage=damage,
                    closed=closed, skipped_chunks=tuple(off for off, _ in sc.skipped), expected_count=sc.expected)
