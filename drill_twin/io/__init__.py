"""I/O layer: bags (rosbag2 MCAP/sqlite3, bare MCAP, ROS 1). Imports no rclpy.

See :mod:`drill_twin.io.bags` for the public functions.
"""

from .bags import (
    BagInfo,
    FloatSeries,
    RepairResult,
    TopicInfo,
    bag_info,
    format_info,
    read_float_series,
    repair_bag,
    write_float_bag,
    write_float_bag1,
    write_float_mcap,
)

__all__ = [
    "BagInfo",
    "FloatSeries",
    "RepairResult",
    "TopicInfo",
    "bag_info",
    "format_info",
    "read_float_series",
    "repair_bag",
    "write_float_bag",
    "write_float_bag1",
    "write_float_mcap",
]
