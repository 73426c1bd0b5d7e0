"""Writing bags of numeric time series: rosbag2 (MCAP or sqlite3), bare ROS 2 MCAP, ROS 1.

Used by the sample-log generator, the tests and users who turn their own arrays into
bags. Times are int nanoseconds; values are written as given (no unit conversion).
Topics are stored absolute (``/`` + name). No rclpy here. :data:`WRITERS` maps each
format to its writer, as :data:`~drill_twin.io.bagformats.READERS` does for the readers (the
keys are the formats :func:`~drill_twin.io.bagformats.locate` finds); :func:`write_series`
dispatches on it.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BagError
from .mcapwrite import McapStreamWriter, msgdef_for
from .numeric import data_field_kind, encode_scalar_only

__all__ = ["write_float_bag", "write_float_mcap", "write_float_bag1", "WRITERS", "write_series"]


def _prepare(series: Mapping[str, tuple[Any, Any]], msgtype: str) -> tuple[str, list[tuple[str, NDArray[np.int64], NDArray[Any]]]]:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    prim, only = data_field_kind(store.fielddefs.get(msgtype))
    if prim is None or not only:
        raise BagError(f"cannot write {msgtype}: writing supports types whose only field is a numeric 'data' "
                       f"(std_msgs/msg/Float64, Float32, Int32, ...)")
    if not series:
        raise BagError("nothing to write: no series given")
    prepared = []
    for topic, pair in series.items():
        try:
            t_raw, v_raw = pair
        except (TypeError, ValueError) as err:
            raise BagError(f"series {topic!r}: expected a (t_ns, values) pair") from err
        t = np.asarray(t_raw)
        v = np.asarray(v_raw, dtype=np.float64)
        if t.ndim != 1 or v.ndim != 1 or t.shape != v.shape:
            raise BagError(f"series {topic!r}: t_ns and values must be 1-D of one length, got {t.shape} and {v.shape}")
        if t.size and not np.issubdtype(t.dtype, np.integer):
            raise BagError(f"series {topic!r}: t_ns must be integer nanoseconds, got dtype {t.dtype}")
        if t.size and int(t.min()) < 0:
            raise BagError(f"series {topic!r}: t_ns must be >= 0 ns, got {int(t.min())}")
        name = "/" + topic.lstrip("/")
        prepared.append((name, t.astype(np.int64), v))
    return prim, prepared


def _interleaved(prepared: list[tuple[str, NDArray[np.int64], NDArray[Any]]], prim: str, cdr: bool
                 ) -> Iterable[tuple[int, int, bytes]]:
    """(series index, t_ns, raw) merged by time, stable (ties keep series order)."""
    idx = np.concatenate([np.full(len(t), i) for i, (_, t, _) in enumerate(prepared)]) if prepared else np.empty(0)
    ts = np.concatenate([t for _, t, _ in prepared])
    raws = [r for _, _, v in prepared for r in encode_scalar_only(v, prim, cdr=cdr)]
    order = np.lexsort((idx, ts)) if len(ts) else np.empty(0, dtype=np.int64)
    for k in order:
        yield int(idx[k]), int(ts[k]), raws[k]


def write_float_bag(out: str | os.PathLike[str], series: Mapping[str, tuple[Any, Any]], storage: str = "mcap",
                    msgtype: str = "std_msgs/msg/Float64", custom_data: Mapping[str, str] | None = None) -> Path:
    """Write a rosbag2 bag (version 9) of numeric topics with rosbags' Writer; returns the bag dir.

    ``series``: topic -> (t_ns int64 [ns], values [unit of the topic]); topics are stored
    absolute (``/`` + name). ``storage``: ``mcap`` (what ``ros2 bag`` and Foxglove open)
    or ``sqlite3``. ``out`` must not exist. ``custom_data``: rosbag2's string map in
    ``metadata.yaml`` (``bag import`` records each topic's unit there, :mod:`.units`).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
    if storage not in plugins:
        raise BagError(f"unknown storage {storage!r} (use mcap or sqlite3)")
    out = Path(out)
    if out.exists():
        raise BagError(f"{out} exists already; not overwriting")
    prim, prepared = _prepare(series, msgtype)
    store = get_typestore(Stores.ROS2_KILTED)
    writer = Writer(out, version=9, storage_plugin=plugins[storage])
    try:
        for k, v in (custom_data or {}).items():
            writer.set_custom_data(str(k), str(v))
        writer.open()
        conns = [writer.add_connection(name, msgtype, typestore=store) for name, _, _ in prepared]
        for i, t, raw in _interleaved(prepared, prim, cdr=True):
            writer.write(conns[i], t, raw)
        writer.close()
    except BagError:
        raise
    except Exception as err:  # noqa: BLE001 - translate rosbags/OS errors
        shutil.rmtree(out, ignore_errors=True)
        raise BagError(f"cannot write bag {out}: {err}") from err
    return out


def write_float_mcap(out: str | os.PathLike[str], series: Mapping[str, tuple[Any, Any]],
                     msgtype: str = "std_msgs/msg/Float64", compression: str = "none",
                     chunk_size: int = 256 * 1024, custom_data: Mapping[str, str] | None = None) -> Path:
    """Write a bare ROS 2 ``.mcap`` file (mcap library) of numeric topics; returns its path.

    Like rosbag2's MCAP writer, channels carry ``topic_type_hash`` and the file a ``rosbag2``
    metadata record (with ``custom_data``, e.g. the topics' units, :mod:`.units`)."""
    out = Path(out)
    if out.exists():
        raise BagError(f"{out} exists already; not overwriting")
    prim, prepared = _prepare(series, msgtype)
    text, digest = msgdef_for(msgtype)
    w = McapStreamWriter(out, chunk_size=chunk_size, compression=compression,
                         custom_data={str(k): str(v) for k, v in (custom_data or {}).items()})
    try:
        ids = [w.add_channel(name, msgtype, schema_text=text, type_hash=digest) for name, _, _ in prepared]
        for i, t, raw in _interleaved(prepared, prim, cdr=True):
            w.write(ids[i], t, raw)
    finally:
        w.close()
    return out


def write_float_bag1(out: str | os.PathLike[str], series: Mapping[str, tuple[Any, Any]],
                     msgtype: str = "std_msgs/msg/Float64") -> Path:
    """Write a ROS 1 ``.bag`` file (rosbags' rosbag1 Writer) of numeric topics; returns its path."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    out = Path(out)
    if out.exists():
        raise BagError(f"{out} exists already; not overwriting")
    prim, prepared = _prepare(series, msgtype)
    store = get_typestore(Stores.ROS1_NOETIC)
    try:
        with Writer(out) as writer:
            conns = [writer.add_connection(name, msgtype, typestore=store) for name, _, _ in prepared]
            for i, t, raw in _interleaved(prepared, prim, cdr=False):
                writer.write(conns[i], t, raw)
    except Exception as err:  # noqa: BLE001 - translate rosbags/OS errors
        out.unlink(missing_ok=True)
        raise BagError(f"cannot write ROS 1 bag {out}: {err}") from err
    return out


def _rosbag2_mcap(out: str | os.PathLike[str], series: Mapping[str, tuple[Any, Any]], **kw: Any) -> Path:
    return write_float_bag(out, series, storage="mcap", **kw)


def _rosbag2_sqlite3(out: str | os.PathLike[str], series: Mapping[str, tuple[Any, Any]], **kw: Any) -> Path:
    return write_float_bag(out, series, storage="sqlite3", **kw)


#: format -> its writer ``(out, series, *, msgtype=..., custom_data=...)``; the format a reader
#: finds in what it wrote is the key (``test_bags.py`` writes and reads each).
WRITERS: dict[str, Callable[..., Path]] = {
    "rosbag2/mcap": _rosbag2_mcap,
    "rosbag2/sqlite3": _rosbag2_sqlite3,
    "mcap": write_float_mcap,
    "ros1": write_float_bag1,
}


def write_series(out: str | os.PathLike[str], series: Mapping[str, tuple[Any, Any]], fmt: str = "rosbag2/mcap",
                 **kw: Any) -> Path:
    """Write ``series`` (topic -> (t_ns, values)) as a bag of format ``fmt`` (a key of :data:`WRITERS`)."""
    if fmt not in WRITERS:
        raise BagError(f"unknown bag format {fmt!r} (use {', '.join(WRITERS)})")
    if fmt == "ros1" and kw.pop("custom_data", None):
        raise BagError("a ROS 1 bag has no place for custom data (the topics' units): write rosbag2 or mcap")
    return WRITERS[fmt](out, series, **kw)
