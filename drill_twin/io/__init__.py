"""I/O layer: bags (rosbag2 MCAP/sqlite3, bare MCAP, ROS 1). Imports no rclpy.

See :mod:`drill_twin.io.bags` for the public functions. They load with their first use (the bag
libraries take half a second to import, which a command that reads no bag should not pay).
"""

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


def __getattr__(name: str):
    if name in __all__:
        from . import bags

        return getattr(bags, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
