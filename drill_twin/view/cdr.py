"""Decoders for the CDR payloads the view reads (no rclpy): Float64 and rosgraph_msgs/Clock.

A serialized ROS 2 message starts with a 4-byte encapsulation header: ``00 01`` is
little-endian CDR, ``00 00`` big-endian (then two option bytes). The body is aligned
from the end of that header.
"""

from __future__ import annotations

import struct

from ..errors import DrillTwinError

__all__ = ["CdrError", "float64_data", "clock_ns"]

_LE = struct.Struct("<d")
_BE = struct.Struct(">d")
_TIME_LE = struct.Struct("<iI")
_TIME_BE = struct.Struct(">iI")


class CdrError(DrillTwinError):
    """A payload that is not the CDR of the expected type."""


def _little(buf: bytes, need: int, what: str) -> bool:
    if len(buf) < 4 + need or buf[0] != 0:
        raise CdrError(f"{what}: {len(buf)} bytes is not a CDR-encapsulated message of that type")
    if buf[1] == 1:
        return True
    if buf[1] == 0:
        return False
    raise CdrError(f"{what}: unknown CDR encapsulation 0x{buf[0]:02x}{buf[1]:02x}")


def float64_data(buf: bytes) -> float:
    """``data`` of a serialized ``std_msgs/msg/Float64``."""
    s = _LE if _little(buf, 8, "std_msgs/msg/Float64") else _BE
    return s.unpack_from(buf, 4)[0]


def clock_ns(buf: bytes) -> int:
    """``clock`` [ns] of a serialized ``rosgraph_msgs/msg/Clock``."""
    s = _TIME_LE if _little(buf, 8, "rosgraph_msgs/msg/Clock") else _TIME_BE
    sec, nsec = s.unpack_from(buf, 4)
    return sec * 1_000_000_000 + nsec
