"""``drill-twin record --out DIR [--topics T ...] [--duration-s S] [--use-sim-time] [--ros-args ...]``: record in the foreground.

The same code as ``recorder_node`` (:mod:`drill_twin.ros.recorder_node`): raw
subscriptions into a rosbag2 MCAP bag, closed on Ctrl-C/SIGTERM.
"""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("record", help="record the twin's topics (or --topics) into a rosbag2 MCAP bag",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", "-o", required=True, help="bag directory to create (must not exist)")
    p.add_argument("--topics", nargs="+", default=None, metavar="TOPIC",
                   help="topics to record (default: the plant's and controller's, /clock, /diagnostics)")
    p.add_argument("--duration-s", type=float, default=None, metavar="S",
                   help="stop by itself after S seconds of wall time (default: until Ctrl-C/SIGTERM)")
    p.add_argument("--use-sim-time", action="store_true", help="stamp with /clock (lock-step twin)")
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                   help="ROS arguments for the node (e.g. -r __ns:=/rig1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..errors import BagError, ConfigError
    from ..ros.recorder_node import run as record

    if Path(args.out).exists():
        raise BagError(f"{args.out} exists already; choose a new --out directory")
    ros = ["--ros-args", *args.ros_args] if args.ros_args or args.use_sim_time else []
    if args.use_sim_time:
        ros += ["-p", "use_sim_time:=true"]
    if args.duration_s is not None and not args.duration_s > 0:
        raise ConfigError(f"--duration-s must be > 0 s, got {args.duration_s}")
    return record(args.out, args.topics, ros, args.duration_s)
