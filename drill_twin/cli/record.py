"""``drill-twin record --out DIR [--topics T ...] [--duration-s S] [--use-sim-time] [--ros-args ...]``: record in the foreground.

The same code as ``recorder_node`` (:mod:`drill_twin.ros.recorder_node`): raw
subscriptions into a rosbag2 MCAP bag, closed on Ctrl-C/SIGTERM.
"""

from __future__ import annotations

import argparse

from ..ros.args import add_record_args  # no rclpy: shared with recorder_node

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("record", help="record the twin's topics (or --topics) into a rosbag2 MCAP bag",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_record_args(p)
    p.add_argument("--use-sim-time", action="store_true", help="stamp with /clock (lock-step twin)")
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                   help="ROS arguments for the node (e.g. -r __ns:=/rig1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..errors import BagError
    from ..ros.recorder_node import run as record

    if Path(args.out).exists():
        raise BagError(f"{args.out} exists already; choose a new --out directory")
    ros = ["--ros-args", *args.ros_args] if args.ros_args or args.use_sim_time else []
    if args.use_sim_time:
        ros += ["-p", "use_sim_time:=true"]
    from .common import check_number, check_ros_name

    if args.duration_s is not None:
        check_number("--duration-s", args.duration_s, 0.0, None, "s", lo_open=True)
    for t in args.topics or ():
        check_ros_name("--topics", t)
    return record(args.out, args.topics, ros, args.duration_s)
