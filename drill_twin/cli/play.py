"""``drill-twin play BAG [--rate R] [--topics T ...] [--remap OLD:=NEW] [--loop] [--clock] [--start-s S] [--end-s S]``.

Republishes a bag's messages with their original timing (the same code as
``player_node``, :mod:`drill_twin.ros.player_node`). Raw playback: no unit conversion.
"""

from __future__ import annotations

import argparse

from ..ros.args import add_play_args  # no rclpy: the arguments are shared with player_node

__all__ = ["register", "run", "add_play_args"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("play", help="republish a bag with its original timing",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_play_args(p)
    p.add_argument("--view", action="store_true",
                   help="also start the live view (Foxglove ws://127.0.0.1:8765, dashboard http://127.0.0.1:8080/)")
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                   help="ROS arguments for the node (e.g. -r __ns:=/rig1)")
    p.set_defaults(func=run)


def check_play_args(args: argparse.Namespace) -> None:
    """Every player argument checked before any node starts (ConfigError: one error line)."""
    from .common import check_number, check_remap, check_ros_name

    check_number("--rate", args.rate, 0.0, 1e6, lo_open=True)
    check_number("--wait-s", args.wait_s, 0.0, 3600.0, "s")
    for flag, v in (("--start-s", args.start_s), ("--end-s", args.end_s)):
        if v is not None:
            check_number(flag, v, 0.0, None, "s")
    for t in args.topics or ():
        check_ros_name("--topics", t)
    for r in args.remap or ():
        check_remap("--remap", r)


def run(args: argparse.Namespace) -> int:
    from ..ros.player_node import run as play

    check_play_args(args)

    ros_args = ["--ros-args", *args.ros_args] if args.ros_args else []
    view_args = getattr(args, "view_args", [] if getattr(args, "view", False) else None)
    if view_args is None:
        return play(args, ros_args)
    from .view import ViewProcess

    with ViewProcess(extra=view_args, ready=True):  # servers up before the first message is played
        return play(args, ros_args)
