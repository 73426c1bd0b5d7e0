"""``drill-twin play BAG [--rate R] [--topics T ...] [--remap OLD:=NEW] [--loop] [--clock] [--start-s S] [--end-s S]``.

Republishes a bag's messages with their original timing (the same code as
``player_node``, :mod:`drill_twin.ros.player_node`). Raw playback: no unit conversion.
"""

from __future__ import annotations

import argparse

__all__ = ["register", "run", "add_play_args"]


def add_play_args(p: argparse.ArgumentParser) -> None:
    """The player's arguments (shared with ``python -m drill_twin.ros.player_node``; no rclpy here)."""
    p.add_argument("bag", help="bag: rosbag2 directory, .mcap file or ROS 1 .bag")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0)")
    p.add_argument("--topics", nargs="+", default=None, metavar="TOPIC", help="play only these topics")
    p.add_argument("--remap", action="append", default=[], metavar="OLD:=NEW", help="publish topic OLD as NEW")
    p.add_argument("--loop", action="store_true", help="play again from the start at the end")
    p.add_argument("--clock", action="store_true", help="also publish /clock with the bag's time")
    p.add_argument("--start-s", type=float, default=None, metavar="S",
                   help="start S seconds after the bag's first message (default: at its start)")
    p.add_argument("--end-s", type=float, default=None, metavar="S",
                   help="stop S seconds after the bag's first message (default: at its end)")
    p.add_argument("--wait-s", type=float, default=2.0,
                   help="wait up to this for subscribers on every played topic before starting [s] (default 2)")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("play", help="republish a bag with its original timing",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_play_args(p)
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                   help="ROS arguments for the node (e.g. -r __ns:=/rig1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..ros.player_node import run as play

    return play(args, ["--ros-args", *args.ros_args] if args.ros_args else [])
