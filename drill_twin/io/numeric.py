"""Numeric ``data`` messages: which types qualify, and fast CDR / ROS 1 (de)serialization.

A message qualifies when its type has a field ``data`` of a numeric ROS primitive
(``std_msgs/msg/Float64``, ``Float32``, the ``Int*``/``UInt*`` family, ``Bool``, or any
user type with such a field). Types whose *only* field is ``data`` (all of std_msgs'
numeric types) are decoded in bulk with numpy; others go through the rosbags typestore.
No rclpy here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "NUMERIC_PRIMITIVES",
    "data_field_kind",
    "decode_scalar_only",
    "encode_scalar_only",
    "CDR_LE_HEADER",
]

#: ROS primitive name -> numpy dtype (little-endian) of the value.
NUMERIC_PRIMITIVES: dict[str, str] = {
    "float64": "<f8",
    "float32": "<f4",
    "int8": "<i1",
    "uint8": "<u1",
    "byte": "<u1",
    "char": "<u1",
    "octet": "<u1",
    "int16": "<i2",
    "uint16": "<u2",
    "int32": "<i4",
    "uint32": "<u4",
    "int64": "<i8",
    "uint64": "<u8",
    "bool": "<u1",
}

#: CDR little-endian encapsulation header (the ROS 2 default, what rclpy publishes).
CDR_LE_HEADER = b"\x00\x01\x00\x00"
_CDR_BE = 0x00


def data_field_kind(fielddefs: object) -> tuple[str | None, bool]:
    """From a rosbags ``typestore.fielddefs[msgtype]`` entry: (primitive of ``data`` or None, only-field).

    ``primitive`` is None when the type has no numeric scalar ``data`` field.
    """
    try:
        _consts, fields = fielddefs  # type: ignore[misc]
        for name, desc in fields:
            if name != "data":
                continue
            nodetype, spec = desc
            if int(nodetype) == 1 and isinstance(spec, tuple) and spec[0] in NUMERIC_PRIMITIVES:
                return spec[0], len(fields) == 1
            return None, False
    except (TypeError, ValueError):
        pass
    return None, False


def decode_scalar_only(raws: Sequence[bytes], primitive: str, *, cdr: bool) -> NDArray[np.float64]:
    """Decode messages whose only field is a numeric ``data`` into float64 [same unit as logged].

    ``cdr=True``: ROS 2 CDR with its 4-byte encapsulation header (LE or BE);
    ``cdr=False``: ROS 1 serialization (little-endian, no header).
    Raises ValueError on a message too short or of an unknown encapsulation.
    """
    dtype = np.dtype(NUMERIC_PRIMITIVES[primitive])
    size = dtype.itemsize
    off = 4 if cdr else 0
    n = len(raws)
    if n == 0:
        return np.empty(0, dtype=np.float64)
    lengths = {len(r) for r in raws}
    if len(lengths) == 1 and (length := lengths.pop()) >= off + size:
        buf = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(n, length)
        if not cdr or bool(np.all(buf[:, 1] == 1)):
            vals = np.ascontiguousarray(buf[:, off : off + size]).view(dtype).reshape(n)
            return vals.astype(np.float64)
    # slow path: mixed lengths or big-endian messages
    out = np.empty(n, dtype=np.float64)
    for i, raw in enumerate(raws):
        if len(raw) < off + size:
            raise ValueError(f"message {i} is {len(raw)} bytes, too short for one {primitive}")
        order = "<"
        if cdr:
            if raw[1] not in (0, 1):
                raise ValueError(f"message {i} has an unknown CDR encapsulation {raw[:2].hex()}")
            order = "<" if raw[1] == 1 else ">"
        out[i] = np.frombuffer(raw, dtype=dtype.newbyteorder(order), count=1, offset=off)[0]
    return out


def encode_scalar_only(values: NDArray[np.float64], primitive: str, *, cdr: bool = True) -> list[bytes]:
    """Serialize values as messages whose only field is ``data`` (CDR LE with header, or ROS 1)."""
    dtype = np.dtype(NUMERIC_PRIMITIVES[primitive])
    arr = np.asarray(values)
    if primitive == "bool":
        arr = arr != 0
    raw = arr.astype(dtype).tobytes()
    size = dtype.itemsize
    if not cdr:
        return [raw[i : i + size] for i in range(0, len(raw), size)]
    return [CDR_LE_HEADER + raw[i : i + size] for i in range(0, len(raw), size)]

