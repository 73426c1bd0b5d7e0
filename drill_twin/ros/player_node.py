"""player_node: republish a bag's messages with their original timing.

``python -m drill_twin.ros.player_node BAG [--rate R] [--topics T ...] [--remap OLD:=NEW ...]
[--loop] [--clock] [--start-s S] [--end-s S] [--wait-s S] [--ros-args ...]`` (also ``player_node`` and ``drill-twin play``).

* Reads every format :mod:`drill_twin.io.bags` reads (rosbag2 MCAP/sqlite3, bare MCAP,
  ROS 1, killed recordings); messages go out as recorded (raw CDR; ROS 1 converted to
  CDR), no unit conversion: a field log in rpm stays in rpm.
* Timing: message k is published at ``start + (t_k - t_0) / rate`` on the wall clock
  (``t`` = the bag's log time). ``--clock`` also publishes ``/clock`` = the bag time of
  each message before it, so nodes with ``use_sim_time:=true`` follow the log.
* Topic names: as in the bag, remapped with ``--remap OLD:=NEW`` (names compared without
  the leading ``/``); relative targets resolve in the player's namespace.
* QoS: the recorded offered profile's reliability/durability when the bag has one, else
  reliable, volatile, keep-last ``queue_depth``.
* Before the first message the player waits up to ``--wait-s`` (default 2 s) until every
  played topic has a subscriber, since DDS discovery takes time and the first messages
  would otherwise be lost. ``--wait-for TOPIC`` (repeatable) waits for those topics only:
  playback starts once each has a subscriber (up to ``--wait-s``), so a reader of some topics
  gets them from the first message however long discovery takes; the other topics' messages
  that went to no one are reported.
* The end of the bag (without ``--loop``): the player waits until every matched subscriber
  has acknowledged every message (up to ``--ack-timeout-s``, default 30 s; a topic whose
  readers did not is named in a ``warning:`` line), so the last message is not lost with
  the exiting process; exit 0. SIGINT/SIGTERM stop playback; exit 0.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..errors import ConfigError, DrillTwinError
from ..io.bags import RawMessages, RawTopic, read_raw
from .args import add_play_args
from .common import run_node
from .recorder_node import message_class

__all__ = ["PlayerNode", "parse_remaps", "main", "add_play_args"]

_CLOCK_TYPE = "rosgraph_msgs/msg/Clock"


def parse_remaps(items: Sequence[str] | None) -> dict[str, str]:
    """``OLD:=NEW`` pairs -> {old without leading '/': new}."""
    out: dict[str, str] = {}
    for it in items or []:
        old, sep, new = it.partition(":=")
        if not sep or not old.strip() or not new.strip():
            raise ConfigError(f"--remap {it!r} must look like OLD:=NEW (e.g. dmm/bit_speed:=/field/bit_speed)")
        out[old.strip().lstrip("/")] = new.strip()
    return out


def _qos_for(topic: RawTopic, depth: int) -> QoSProfile:
    rel, dur = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE
    if topic.qos:
        q = topic.qos[0]
        if str(q.get("reliability", "")).lower() in ("best_effort", "2"):
            rel = ReliabilityPolicy.BEST_EFFORT
        if str(q.get("durability", "")).lower() in ("transient_local", "1"):
            dur = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=rel, durability=dur)


class PlayerNode(Node):
    """Publishes the messages of ``bag`` on their (remapped) topics; :meth:`play` runs it."""

    def __init__(self, bag: RawMessages, *, rate: float = 1.0, remap: dict[str, str] | None = None,
                 loop: bool = False, clock: bool = False, wait_s: float = 2.0, queue_depth: int = 1000,
                 node_name: str = "player", ack_timeout_s: float = 30.0,
                 wait_for: Sequence[str] = ()) -> None:
        super().__init__(node_name)
        if not rate > 0:
            raise ConfigError(f"--rate must be > 0, got {rate}")
        if wait_s < 0:
            raise ConfigError(f"--wait-s must be >= 0 s, got {wait_s}")
        if not ack_timeout_s >= 0:
            raise ConfigError(f"--ack-timeout-s must be >= 0 s, got {ack_timeout_s}")
        self.bag, self.rate, self.loop, self.wait_s = bag, float(rate), bool(loop), float(wait_s)
        self.ack_timeout_s = float(ack_timeout_s)
        remap = dict(remap or {})
        unknown = [old for old in remap if old not in {t.name.lstrip("/") for t in bag.topics}]
        if unknown:
            raise ConfigError(f"--remap names topics not played: {', '.join(unknown)}; "
                              f"played: {', '.join(t.name for t in bag.topics)}")
        self.pubs: list[Any] = []
        self.names: list[str] = []
        skipped = []
        for t in bag.topics:
            name = remap.get(t.name.lstrip("/"), t.name)
            self.names.append(self.resolve_topic_name(name))
            try:
                cls = message_class(t.msgtype)
            except DrillTwinError as err:  # a field log's own type that this environment lacks
                skipped.append(f"{t.name} ({err})")
                self.pubs.append(None)
                continue
            self.pubs.append(self.create_publisher(cls, name, _qos_for(t, queue_depth)))
        self.wait_for: list[int] = []  # indices of the topics --wait-for names
        for w in wait_for:
            hits = [i for i, t in enumerate(bag.topics) if self.pubs[i] is not None and w.lstrip("/") in
                    (t.name.lstrip("/"), remap.get(t.name.lstrip("/"), t.name).lstrip("/"), self.names[i].lstrip("/"))]
            if not hits:
                raise ConfigError(f"--wait-for {w}: not a played topic; played: "
                                  f"{', '.join(n for n, p in zip(self.names, self.pubs) if p is not None)}")
            self.wait_for.extend(i for i in hits if i not in self.wait_for)
        if skipped and all(p is None for p in self.pubs):
            raise DrillTwinError(f"nothing to play from {bag.path}: {'; '.join(skipped)}")
        for what in skipped:
            self.get_logger().warning(f"not playing {what}")
        self.clock_pub = None
        if clock:
            self.clock_pub = self.create_publisher(message_class(_CLOCK_TYPE), "/clock",
                                                   QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.published = 0
        self.unreceived: dict[int, int] = {}  # topic index -> messages published with no matched subscriber

    def wait_for_subscribers(self) -> bool:
        """Wait (up to wait_s) until every played topic (and /clock when played) has a subscriber; past
        wait_s, go on waiting (at most 10 s more) while a subscriber the graph already shows is not matched
        yet: a reader of only some topics gets its topics from the first message."""
        deadline = time.monotonic() + self.wait_s
        pubs = [p for p in (*self.pubs, self.clock_pub) if p is not None]
        if self.wait_for:
            pubs = [self.pubs[i] for i in self.wait_for]
        while rclpy.ok(context=self.context):
            if all(p.get_subscription_count() > 0 for p in pubs):
                return True
            now = time.monotonic()
            if self.wait_for:
                if now >= deadline:
                    return False
                time.sleep(0.02)
                continue
            if now >= deadline:
                unmatched = [p for p in pubs if p.get_subscription_count() < self.count_subscribers(p.topic_name)]
                if not unmatched or now >= deadline + 10.0:
                    return False
            time.sleep(0.02)
        return False

    def play(self) -> int:
        """Play (and loop) the bag; returns the number of messages published."""
        bag = self.bag
        if not self.wait_for_subscribers():
            lonely = [n for n, p in zip(self.names, self.pubs) if p is not None and p.get_subscription_count() == 0]
            if lonely:
                self.get_logger().info(f"no subscriber yet on {', '.join(lonely)}; playing anyway")
        clock_cls = message_class(_CLOCK_TYPE) if self.clock_pub is not None else None
        t0 = int(bag.t_ns[0])
        while rclpy.ok(context=self.context):
            start = time.monotonic()
            last_clock = None
            for k in range(len(bag)):
                t = int(bag.t_ns[k])
                due = start + (t - t0) * 1e-9 / self.rate
                while True:
                    now = time.monotonic()
                    if now >= due or not rclpy.ok(context=self.context):
                        break
                    time.sleep(min(due - now, 0.05))
                if not rclpy.ok(context=self.context):
                    return self.published
                if clock_cls is not None and t != last_clock:
                    msg = clock_cls()
                    msg.clock.sec, msg.clock.nanosec = divmod(t, 1_000_000_000)
                    self.clock_pub.publish(msg)
                    last_clock = t
                pub = self.pubs[int(bag.topic_index[k])]
                if pub is None:
                    continue
                if not pub.get_subscription_count():  # nobody to receive it: said at the end
                    i = int(bag.topic_index[k])
                    self.unreceived[i] = self.unreceived.get(i, 0) + 1
                pub.publish(bag.data[k])
                self.published += 1
            if not self.loop:
                break
        for i, n in sorted(self.unreceived.items()):
            sys.stderr.write(f"warning: {n} messages of {self.names[i]} went out while it had no subscriber "
                             f"(no reader received them)\n")
        self.await_acks()
        return self.published

    def await_acks(self) -> list[str]:
        """Wait (up to ``ack_timeout_s`` in all) until every matched reader has acknowledged every message.

        The topics whose readers did not (named in a ``warning:`` line) are returned.
        """
        end = time.monotonic() + self.ack_timeout_s
        late = []
        for name, p in zip([*self.names, "/clock"], [*self.pubs, self.clock_pub]):
            if p is None or not p.get_subscription_count():
                continue
            rem = max(0.0, end - time.monotonic())
            if not p.wait_for_all_acked(Duration(nanoseconds=int(rem * 1e9))):
                late.append(name)
        if late:
            sys.stderr.write(f"warning: not every subscriber acknowledged the last messages within "
                             f"{self.ack_timeout_s:g} s on {', '.join(late)}: they may have lost some\n")
        return late


def run(ns: argparse.Namespace, ros_args: Sequence[str]) -> int:
    """Load the bag (errors before any ROS start), then play it; exit code."""
    if not ns.rate > 0:
        raise ConfigError(f"--rate must be > 0, got {ns.rate}")
    remap = parse_remaps(ns.remap)
    for flag, v in (("--start-s", ns.start_s), ("--end-s", ns.end_s)):
        if v is not None and not (v >= 0 and v == v):
            raise ConfigError(f"{flag} must be >= 0 s, got {v}")
    if ns.start_s is not None and ns.end_s is not None and ns.end_s < ns.start_s:
        raise ConfigError(f"--end-s ({ns.end_s} s) is before --start-s ({ns.start_s} s)")
    bag = read_raw(ns.bag, ns.topics)
    if ns.clock and any(t.name == "/clock" for t in bag.topics):
        # --clock publishes the bag's time itself: the recorded /clock would be a second clock
        sys.stderr.write("note: --clock given; not replaying the bag's own /clock\n")
        keep = [t.name for t in bag.topics if t.name != "/clock"]
        if not keep:
            raise DrillTwinError(f"bag {bag.path} has only /clock; nothing to play with --clock")
        bag = read_raw(ns.bag, keep)
    bag = bag.window(ns.start_s, ns.end_s)
    ack = getattr(ns, "ack_timeout_s", 30.0)

    def build() -> PlayerNode:
        return PlayerNode(bag, rate=ns.rate, remap=remap, loop=ns.loop, clock=ns.clock, wait_s=ns.wait_s,
                          ack_timeout_s=ack, wait_for=getattr(ns, "wait_for", ()))

    def body(node: PlayerNode, executor: Any) -> int:
        node.play()
        return 0

    def close(node: PlayerNode) -> None:
        sys.stderr.write(f"played {node.published} messages from {bag.path}\n")

    return run_node(build, body=body, on_exit=close, args=["player_node", *ros_args])


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    cut = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    # split by hand: rclpy's remove_ros_args would also eat our OLD:=NEW arguments (legacy remaps)
    own, ros_args = argv[1:cut], argv[cut:]
    p = argparse.ArgumentParser(prog="player_node", description="republish a bag with its original timing")
    add_play_args(p)
    ns = p.parse_args(own)
    try:
        return run(ns, ros_args)
    except DrillTwinError as err:
        sys.stderr.write(f"error: {err}\n")
        return 2


if __name__ == "__main__":
    sys.exit(main())
