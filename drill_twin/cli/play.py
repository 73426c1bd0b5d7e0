"""``drill-twin play BAG [--rate R] [--topics T ...] [--remap OLD:=NEW] [--loop] [--clock]``.

Republishes a bag's messages with their original timing (the same code as
``player_node``, :mod:`drill_twin.ros.player_node`). Raw playback: no unit conversion.
"""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from ..ros.player_node import add_play_args

    p = sub.add_parser("play", help="republish a bag with its original timing",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_play_args(p)
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                   help="ROS arguments for the node (e.g. -r __ns:=/rig1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..ros.player_node import run as play

    return play(args, ["--ros-args", *args.ros_args] if args.ros_args else [])
