"""Command-line arguments of the player, the recorder and the view, shared by the nodes and the CLI.

No rclpy here (``drill-twin --help`` must not load ROS): ``drill_twin.cli`` (play, record,
view and :class:`OneLineParser`) and ``drill_twin.ros`` (player_node, recorder_node,
view_node) all import these, so the nodes never import the CLI.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["OneLineParser", "add_play_args", "add_record_args", "add_view_args"]


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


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
    p.add_argument("--wait-for", action="append", default=[], metavar="TOPIC",
                   help="start as soon as TOPIC (a played topic, by its bag or remapped name; repeatable) has a "
                        "subscriber, whatever the other topics have, waiting up to --wait-s for it")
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


def add_view_args(p: argparse.ArgumentParser) -> None:
    """The view's arguments (shared with ``python -m drill_twin.ros.view_node``)."""
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind both servers to (default 127.0.0.1: this machine only)")
    p.add_argument("--foxglove-port", type=int, default=8765,
                   help="Foxglove WebSocket port (default 8765; 0 = any free port)")
    p.add_argument("--http-port", type=int, default=8080, help="dashboard port (default 8080; 0 = any free port)")
    p.add_argument("--namespace", default=None,
                   help="watch only the twin in this namespace, e.g. /rig1 (default: every twin on the graph)")
    p.add_argument("--stale-s", type=float, default=2.0,
                   help="show 'waiting for the twin' after this long without a DMM sample [s] (default 2)")
    p.add_argument("--cpu-priority", choices=("idle", "low", "normal"), default="idle",
                   help="the view's CPU priority: idle (Linux SCHED_IDLE: it runs only on CPU time the plant and "
                        "the controller leave, and never delays their wake-ups; the default), low (nice 10), normal")
    p.add_argument("--max-rate-hz", type=float, default=200.0,
                   help="forward at most this many messages a second per topic to Foxglove (bursts of 50 pass; "
                        "a real-time twin is forwarded whole; default 200; 0 = every message)")
    p.add_argument("--no-foxglove", action="store_true", help="no Foxglove WebSocket server")
    p.add_argument("--no-dashboard", action="store_true", help="no dashboard page")
    p.add_argument("--write-layout", metavar="FILE", default=None,
                   help="write the Foxglove layout for --namespace to FILE and exit (the shipped one is "
                        "config/foxglove_layout.json)")
