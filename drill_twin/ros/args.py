"""Command-line arguments of the player and the recorder, shared by the nodes and the CLI.

No rclpy here (``drill-twin --help`` must not load ROS): ``drill_twin.cli.play`` /
``drill_twin.cli.record`` and ``drill_twin.ros.player_node`` / ``recorder_node`` all
import these, so neither side imports the other.
"""

from __future__ import annotations

import argparse

__all__ = ["add_play_args", "add_record_args"]


def add_play_args(p: argparse.ArgumentParser) -> None:
    """The player's arguments (``drill-twin play`` and ``python -m drill_twin.ros.player_node``)."""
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
    p.add_argument("--ack-timeout-s", type=float, default=30.0, metavar="S",
                   help="at the end, wait up to this for every subscriber to acknowledge the last messages [s] "
                        "(default 30)")


def add_record_args(p: argparse.ArgumentParser) -> None:
    """The recorder's arguments (``drill-twin record`` and ``python -m drill_twin.ros.recorder_node``)."""
    p.add_argument("--out", "-o", required=True, help="bag directory to create (must not exist)")
    p.add_argument("--topics", nargs="+", default=None, metavar="TOPIC",
                   help="topics to record (default: the plant's and controller's, /clock, /diagnostics)")
    p.add_argument("--duration-s", type=float, default=None, metavar="S",
                   help="stop by itself after S seconds of wall time (default: until Ctrl-C/SIGTERM)")
