"""rosbag2 ``metadata.yaml``: read it, and write it (version 9, MCAP storage) for our own bags.

The layout matches what rosbags' Writer and rosbag2 (Jazzy and later) write, so
``ros2 bag info``/``ros2 bag play`` open the directory. No rclpy here.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ..errors import BagError

__all__ = ["METADATA", "TopicRecord", "read_metadata", "write_metadata", "metadata_info", "serialize_metadata",
           "qos_to_text", "qos_from_text"]

METADATA = "metadata.yaml"


@dataclass(frozen=True)
class TopicRecord:
    """A topic's entry in metadata.yaml. ``type_hash`` is the RIHS01 hash ('' if unknown)."""

    name: str
    msgtype: str
    message_count: int
    type_hash: str = ""
    serialization_format: str = "cdr"
    offered_qos_profiles: tuple[dict[str, Any], ...] = ()


def qos_to_text(qos: Sequence[dict[str, Any]]) -> str:
    """QoS profiles as the YAML text rosbag2 keeps in an MCAP channel's ``offered_qos_profiles``."""
    return yaml.safe_dump([dict(q) for q in qos], sort_keys=False).strip() if qos else ""


def qos_from_text(text: str) -> tuple[dict[str, Any], ...]:
    """Inverse of :func:`qos_to_text`; malformed text gives no profiles (the player then uses defaults)."""
    try:
        items = yaml.safe_load(text) if text else None
    except yaml.YAMLError:
        return ()
    return tuple(dict(q) for q in items if isinstance(q, dict)) if isinstance(items, list) else ()


def read_metadata(bag_dir: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of ``bag_dir/metadata.yaml``."""
    path = Path(bag_dir) / METADATA
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise BagError(f"cannot read {path}: {err.strerror}") from err
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise BagError(f"{path} is not valid YAML ({err.__class__.__name__}); run 'drill-twin bag repair {bag_dir}'") from err
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{path} has no 'rosbag2_bagfile_information'; run 'drill-twin bag repair {bag_dir}'")
    return info


def metadata_info(
    files: Sequence[tuple[str, int, int, int]],
    topics: Sequence[TopicRecord],
    *,
    storage: str = "mcap",
    ros_distro: str = "kilted",
    custom_data: dict[str, str] | None = None,
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping (version 9) of a bag.

    ``files``: (relative path, start [ns since epoch], end [ns], message count) per storage file.
    """
    msg_total = sum(f[3] for f in files)
    starts = [f[1] for f in files if f[3]]
    ends = [f[2] for f in files if f[3]]
    start = min(starts) if starts else 0
    duration = (max(ends) - start) if ends else 0
    info = {
        "version": 9,
        "storage_identifier": storage,
        "relative_file_paths": [f[0] for f in files],
        "duration": {"nanoseconds": int(duration)},
        "starting_time": {"nanoseconds_since_epoch": int(start)},
        "message_count": int(msg_total),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.msgtype,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": [dict(q) for q in t.offered_qos_profiles],
                    "type_description_hash": t.type_hash,
                },
                "message_count": int(t.message_count),
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "files": [
            {
                "path": f[0],
                "starting_time": {"nanoseconds_since_epoch": int(f[1] if f[3] else 0)},
                "duration": {"nanoseconds": int(f[2] - f[1] if f[3] else 0)},
                "message_count": int(f[3]),
            }
            for f in files
        ],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro,
    }
    return info


def serialize_metadata(info: dict[str, Any]) -> str:
    """``info`` as rosbag2's MCAP plugin stores it in the file's ``rosbag2`` metadata record
    (``serialized_metadata``: the mapping itself, not wrapped in ``rosbag2_bagfile_information``)."""
    return yaml.safe_dump(info, sort_keys=False)


def write_metadata(
    bag_dir: Path,
    files: Sequence[tuple[str, int, int, int]],
    topics: Sequence[TopicRecord],
    *,
    storage: str = "mcap",
    ros_distro: str = "kilted",
    custom_data: dict[str, str] | None = None,
) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically (tmp file + rename); see :func:`metadata_info`."""
    info = metadata_info(files, topics, storage=storage, ros_distro=ros_distro, custom_data=custom_data)
    path = Path(bag_dir) / METADATA
    tmp = path.with_suffix(".yaml.tmp")
    try:
        tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False), encoding="utf-8")
        os.replace(tmp, path)
    except OSError as err:
        raise BagError(f"cannot write {path}: {err.strerror}") from err
    return path
