"""recorder_node: record topics, serialized as received, into a rosbag2 MCAP bag.

``python -m drill_twin.ros.recorder_node --out DIR [--topics T ...] [--duration-s S] [--ros-args ...]``
(also the ``recorder_node`` console script and ``drill-twin record``).

* Default topics: the plant's and controller's (:data:`drill_twin.topics.PLANT_TOPICS`,
  :data:`~drill_twin.topics.CONTROLLER_TOPICS`: the plant's command input in either top-drive
  mode, ``top_drive/torque_cmd`` or ``top_drive/speed_ref``), ``/clock`` and ``/diagnostics``. Names are
  resolved in the node's namespace (``-r __ns:=/rig1`` records ``/rig1/dmm/tob``...).
  A topic enters the bag with its first message, so ``/clock`` appears only in lock-step.
* Types: the twin's topics have known types and are subscribed at once. A topic given
  with ``--topics`` that is not one of them is looked up in the ROS graph every
  ``discovery_period_s`` until a publisher shows up (warning after ``discovery_warn_s``).
  Definitions come from rosbags' typestore, or, for types it does not know, from the
  installed Python class (:func:`msgdef_from_class`) with the publisher's RIHS01 hash.
* Subscriptions are raw (``raw=True``): the CDR bytes go into the bag as they came.
  QoS: reliable, keep-last ``queue_depth``; best effort for a topic whose publishers are
  all best effort (a reliable reader would not match them).
* Stamps [ns]: without sim time, the wall clock at reception (as ``ros2 bag record``).
  With ``use_sim_time:=true`` (the lock-step twin publishes ``/clock``), the sim time at
  which the message was *published*: the last ``/clock`` whose DDS source timestamp
  precedes the message's. A message waits (at most 0.3 s) until a later ``/clock`` shows
  that the one before it has arrived, so every lock-step sample gets its own step's time,
  whatever order the executor hands the topics over in.
* Bounded loss: the MCAP chunk is closed and flushed to the OS every ``flush_period_s``
  (wall clock, default 0.5 s), so ``kill -9`` loses what was received in that time (plus, in
  sim time, up to 0.3 s waiting for ``/clock``) and what had not reached the node yet
  (docs/bags.md). SIGINT/SIGTERM close
  the bag (summary + ``metadata.yaml``) and exit 0. ``drill-twin bag repair DIR`` makes a
  killed recording whole.
"""

from __future__ import annotations

import argparse
import bisect
import importlib
import math
import re
import struct
import sys
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import topics as T
from ..errors import DrillTwinError
from ..io.mcapwrite import BagDirWriter, msgdef_for
from .args import add_record_args
from .common import run_node, spin_once
from .compat import take_message

__all__ = ["RecorderNode", "DEFAULT_TOPICS", "KNOWN_TYPES", "main", "build_arg_parser", "msgdef_from_class"]

DEFAULT_TOPICS: tuple[str, ...] = (*T.PLANT_TOPICS, *T.CONTROLLER_TOPICS, T.CLOCK, T.DIAGNOSTICS)
KNOWN_TYPES: dict[str, str] = {
    **{t: T.FLOAT64 for t in (*T.PLANT_TOPICS, *T.CONTROLLER_TOPICS, *T.ESTIMATE_TOPICS)},
    T.CLOCK: "rosgraph_msgs/msg/Clock",
    T.DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
}
_CLOCK_HISTORY = 200_000  # /clock ticks kept to stamp late messages
_WAIT_MAX_S = 0.3  # once /clock has been quiet this long [s, wall], a waiting message takes the last one
_WAIT_CAP_S = 10.0  # and while /clock flows (behind a loaded executor), at most this long
_ACTIVE_S = 1.0  # a topic that gave a message within this [s, wall] may still give older-stamped ones


def _clock_ns(raw: bytes) -> int | None:
    """Sim time [ns] of a serialized rosgraph_msgs/Clock (CDR), None if malformed."""
    if len(raw) < 12 or raw[1] not in (0, 1):
        return None
    sec, nsec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
    return sec * 1_000_000_000 + nsec


def message_class(msgtype: str) -> Any:
    """The Python class of ``pkg/msg/Type`` (imported from the installed ROS package)."""
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError) as err:
        raise DrillTwinError(f"message type {msgtype!r} is not installed in this Python environment") from err


_IDL_TO_MSG = {"double": "float64", "float": "float32", "boolean": "bool", "octet": "byte"}


def _msg_type(idl: str, deps: list[str]) -> str:
    """One field type of ``get_fields_and_field_types()`` in .msg syntax; nested types go to ``deps``."""
    if m := re.fullmatch(r"sequence<(.+?)(?:, ?(\d+))?>", idl):
        inner = _msg_type(m.group(1), deps)
        return f"{inner}[<={m.group(2)}]" if m.group(2) else f"{inner}[]"
    if m := re.fullmatch(r"(.+)\[(\d+)\]", idl):
        return f"{_msg_type(m.group(1), deps)}[{m.group(2)}]"
    if m := re.fullmatch(r"(w?string)<(\d+)>", idl):
        return f"{m.group(1)}<={m.group(2)}"
    if "/" in idl:
        if idl not in deps:
            deps.append(idl)
        return idl
    return _IDL_TO_MSG.get(idl, idl)


def msgdef_from_class(msgtype: str) -> str:
    """A ros2msg definition (with its dependencies, rosbag2's concatenated form) built from the
    installed Python message class, for types rosbags' typestore does not know. Constants are left
    out (they are not needed to decode)."""
    parts: list[str] = []
    deps: list[str] = []
    todo = [msgtype]
    seen: set[str] = set()
    while todo:
        name = todo.pop(0)
        pkg, *_, typ = name.split("/")
        if (pkg, typ) in seen:
            continue
        seen.add((pkg, typ))
        cls = message_class(f"{pkg}/msg/{typ}")
        fields = cls.get_fields_and_field_types()
        lines = [f"{_msg_type(t, deps)} {f}" for f, t in fields.items()]
        parts.append("\n".join(lines) if name == msgtype else f"{'=' * 80}\nMSG: {pkg}/{typ}\n" + "\n".join(lines))
        todo.extend(d for d in deps if tuple(d.split("/")[::2]) not in seen)
    return "\n".join(parts) + "\n"


def _qos_dict(qos: QoSProfile) -> dict[str, Any]:
    """A QoS profile in rosbag2's metadata (v9) form."""

    def dur(d: Any) -> dict[str, int]:
        ns = int(d.nanoseconds)
        return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

    return {
        "history": qos.history.name.lower(),
        "depth": int(qos.depth),
        "reliability": qos.reliability.name.lower(),
        "durability": qos.durability.name.lower(),
        "deadline": dur(qos.deadline),
        "lifespan": dur(qos.lifespan),
        "liveliness": qos.liveliness.name.lower(),
        "liveliness_lease_duration": dur(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


class RecorderNode(Node):
    """Subscribes raw to ``topics`` and streams them into a rosbag2 MCAP bag at ``out``."""

    def __init__(self, out: Path, topics: Sequence[str] | None = None, *, node_name: str = "recorder") -> None:
        super().__init__(node_name)
        self._declare("flush_period_s", 0.5, "wall-clock period of closing and flushing the MCAP chunk "
                      "(bounds what kill -9 loses)", "s", 0.01, 60.0)
        self._declare("discovery_period_s", 0.2, "period of looking up types of user topics in the graph", "s",
                      0.01, 10.0)
        self._declare("discovery_warn_s", 5.0, "warn when a user topic has no publisher after this", "s",
                      0.0, 3600.0)
        self._declare("queue_depth", 5000, "keep-last depth of each subscription [messages]", "", 1, 100000)
        self.flush_period_s = float(self.get_parameter("flush_period_s").value)
        self.queue_depth = int(self.get_parameter("queue_depth").value)
        self.discovery_warn_s = float(self.get_parameter("discovery_warn_s").value)
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        self.writer = BagDirWriter(Path(out))
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._t0 = time.monotonic()
        self._last_flush = time.monotonic()
        self._latest: dict[int, tuple[int, float]] = {}  # channel -> (last stamp written [ns], when [monotonic s])
        # sim time: (publication wall time [ns], sim time [ns]) of each /clock, and messages waiting for theirs
        self._clock_src: list[int] = []
        self._clock_sim: list[int] = []
        self._waiting: deque[tuple[int, int, bytes, float]] = deque()
        self._clock_seen = time.monotonic()  # when the last /clock came [monotonic s]
        self.stamped_late = 0  # messages stamped without the /clock after them (waited past _WAIT_CAP_S)
        self._channels: dict[str, int] = {}
        self._types: dict[str, str] = {}
        self._schemas: dict[str, tuple[str, str]] = {}
        self._subs: dict[str, Any] = {}
        self._pending: dict[str, str] = {}  # resolved name -> name as given
        self._warned: set[str] = set()
        self.dropped = 0
        self._closed = False
        for given in dict.fromkeys(topics or DEFAULT_TOPICS):
            name = self.resolve_topic_name(given)
            known = KNOWN_TYPES.get(given.lstrip("/")) or KNOWN_TYPES.get("/" + given.lstrip("/"))
            if known and (topics is None or self._graph_type(name) in (None, known)):
                self._subscribe(name, known)
            else:
                self._pending[name] = given
        if self.sim_time and T.CLOCK not in self._subs:  # not recorded, but needed for the stamps
            self._clock_sub = self.create_subscription(
                message_class(KNOWN_TYPES[T.CLOCK]), T.CLOCK, lambda raw, info: self._on_raw(T.CLOCK, raw, info),
                QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.queue_depth,
                           reliability=ReliabilityPolicy.RELIABLE), raw=True)
        self._flush_timer = self.create_timer(self.flush_period_s, self._flush_tick, clock=self._steady)
        self._disc_timer = self.create_timer(float(self.get_parameter("discovery_period_s").value),
                                             self._discover, clock=self._steady)
        self._discover()
        self.get_logger().info(f"recording {len(self._subs) + len(self._pending)} topics to {self.writer.out}"
                               + (" (sim time)" if self.sim_time else ""))

    # ------------------------------------------------------------------ setup
    def _declare(self, name: str, default: Any, description: str, unit: str, lo: float, hi: float) -> None:
        d = ParameterDescriptor(description=f"{description}" + (f" [{unit}]" if unit else ""), read_only=True)
        if isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        try:
            self.declare_parameter(name, default, d)
        except Exception as err:  # rclpy's InvalidParameter*Exception
            raise DrillTwinError(f"recorder: parameter '{name}' must be a {type(default).__name__} "
                                 f"in [{lo}, {hi}]{' ' + unit if unit else ''}: {err}") from err

    def _graph_type(self, name: str) -> str | None:
        for topic, types in self.get_topic_names_and_types():
            if topic == name and types:
                return types[0]
        return None

    def _subscribe(self, name: str, msgtype: str) -> None:
        infos = self.get_publishers_info_by_topic(name)
        try:
            cls = message_class(msgtype)
            # the bag needs the definition: find it now, not at the first message
            try:
                self._schemas[name] = msgdef_for(msgtype)
            except DrillTwinError:
                self._schemas[name] = (self._checked_def(msgtype), self._publisher_hash(infos))
        except DrillTwinError as err:
            if name not in self._warned:
                self._warned.add(name)
                self.get_logger().error(f"cannot record {name}: {err}")
            return
        best_effort = bool(infos) and all(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.queue_depth,
                         reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self._types[name] = msgtype
        self._subs[name] = self.create_subscription(cls, name, lambda raw, info, n=name: self._on_raw(n, raw, info), qos,
                                                    raw=True)

    @staticmethod
    def _checked_def(msgtype: str) -> str:
        """Definition from the Python class, checked to parse with rosbags (so readers can decode it)."""
        from rosbags.typesys import get_types_from_msg

        text = msgdef_from_class(msgtype)
        try:
            get_types_from_msg(text, msgtype)
        except Exception as err:  # noqa: BLE001 - rosbags' parser errors
            raise DrillTwinError(f"cannot build a message definition for {msgtype}: {err}") from err
        return text

    @staticmethod
    def _publisher_hash(infos: Sequence[Any]) -> str:
        for info in infos:
            h = getattr(info, "topic_type_hash", None)
            value = getattr(h, "value", b"")
            if value:
                return f"RIHS{int(getattr(h, 'version', 1)):02d}_{bytes(value).hex()}"
        return ""

    def _discover(self) -> None:
        if not self._pending:
            return
        graph = dict(self.get_topic_names_and_types())
        for name, given in list(self._pending.items()):
            types = graph.get(name)
            if types:
                if len(types) > 1:
                    self.get_logger().warning(f"{name} has several types {types}; recording {types[0]}")
                del self._pending[name]
                self._subscribe(name, types[0])
            elif name not in self._warned and time.monotonic() - self._t0 > self.discovery_warn_s:
                self._warned.add(name)
                self.get_logger().warning(f"no publisher of {given} ({name}) yet; still waiting for one")

    # ------------------------------------------------------------------ data path
    def _on_raw(self, name: str, raw: bytes, info: Any = None) -> None:
        if self._closed:
            return
        try:
            self._record(name, raw, info)
        except (OSError, DrillTwinError, ValueError) as err:  # disk full, closed file...: report, never die
            self.dropped += 1
            self.get_logger().error(f"cannot write {name} to the bag: {err}", throttle_duration_sec=5.0)

    def _channel(self, name: str) -> int:
        cid = self._channels.get(name)
        if cid is None:
            pubs = self.get_publishers_info_by_topic(name)
            text, digest = self._schemas[name]
            cid = self._channels[name] = self.writer.add_topic(name, self._types[name], schema_text=text,
                                                               type_hash=digest,
                                                               qos=[_qos_dict(p.qos_profile) for p in pubs[:1]])
        return cid

    def _record(self, name: str, raw: bytes, info: Any) -> None:
        src = int(info.get("source_timestamp", 0) or 0) if isinstance(info, dict) else 0
        if name == T.CLOCK and self.sim_time:
            sim = _clock_ns(raw)
            self._clock_seen = time.monotonic()
            if sim is not None and src > 0:
                self._clock_src.append(src)
                self._clock_sim.append(sim)
                if len(self._clock_src) > _CLOCK_HISTORY:
                    del self._clock_src[: _CLOCK_HISTORY // 2], self._clock_sim[: _CLOCK_HISTORY // 2]
            if name in self._types:
                self._write(self._channel(name), sim if sim is not None else self.get_clock().now().nanoseconds, raw)
            self._release(src)
        elif self.sim_time and src > 0:
            # stamped once the sim time at its publication is known: the /clock published just before it
            self._waiting.append((self._channel(name), src, bytes(raw), time.monotonic()))
            if self._clock_src and self._clock_src[-1] > src:
                self._release(self._clock_src[-1])
        else:
            self._write(self._channel(name), self.get_clock().now().nanoseconds, raw)

    def _sim_at(self, src: int) -> int:
        """Sim time [ns] when a message was published (wall ``src``): the last /clock published before it."""
        k = bisect.bisect_right(self._clock_src, src) - 1
        if k >= 0:
            return self._clock_sim[k]
        if self._clock_sim:  # published before the first /clock we saw: the first sim time
            return self._clock_sim[0]
        return max(self.get_clock().now().nanoseconds, 0)

    def _release(self, before_src: int | None, older_than_s: float | None = None) -> None:
        """Write the waiting messages published before ``before_src`` (all when None), or waiting too long."""
        now = time.monotonic()
        while self._waiting:
            cid, src, raw, recv = self._waiting[0]
            late = older_than_s is not None and now - recv >= older_than_s
            if before_src is not None and src >= before_src and not late:
                break
            self._waiting.popleft()
            self._write(cid, self._sim_at(src), raw)

    def _write(self, cid: int, t_ns: int, raw: bytes) -> None:
        self.writer.write(cid, t_ns, raw)
        self._latest[cid] = (t_ns, time.monotonic())
        if time.monotonic() - self._last_flush >= self.flush_period_s:
            self._flush()

    def _flush_tick(self) -> None:
        if not self._closed:
            try:
                # a message's own /clock may still be queued behind the executor while /clock flows:
                # it waits for a later one (exact); only a quiet /clock (the twin stopped or paused)
                # means there is none coming, and then the last one is its stamp
                quiet = time.monotonic() - self._clock_seen >= _WAIT_MAX_S
                n = len(self._waiting)
                self._release(-1, older_than_s=_WAIT_MAX_S if quiet else _WAIT_CAP_S)
                if not quiet and len(self._waiting) < n:
                    self.stamped_late += n - len(self._waiting)
                    self.get_logger().warning(f"{self.stamped_late} messages stamped without the /clock after them "
                                              f"(it lagged {_WAIT_CAP_S:g} s behind)", throttle_duration_sec=5.0)
                self._flush()
            except (OSError, DrillTwinError, ValueError) as err:
                self.get_logger().error(f"cannot write to the bag: {err}", throttle_duration_sec=5.0)

    def _flush(self) -> None:
        self.writer.flush(self._hold_from_ns())
        self._last_flush = time.monotonic()

    def _hold_from_ns(self) -> int | None:
        """The earliest stamp a message still to come may get; the writer holds those from it on,
        so the file stays in log-time order. With sim time: the oldest of the latest stamps of the
        topics active in the last second (a topic's stamps only grow; one whose messages queue up
        behind the executor is behind), and the least stamp a waiting message can get: the sim
        time at its publication as far as the /clock seen so far tells (a later /clock can only
        raise it). Not the latest /clock: a message of a topic with two writers (/diagnostics from
        plant and controller) can wait behind one published after it, and be stamped below it."""
        if not self.sim_time:
            return None  # stamped on arrival: in order already
        now = time.monotonic()
        marks = [t for t, seen in self._latest.values() if now - seen < _ACTIVE_S]
        if self._waiting:
            marks.append(min(self._sim_at(src) for _cid, src, _raw, _recv in self._waiting))
        return min(marks) if marks else None

    def close(self) -> Path:
        """Close the bag (summary + metadata.yaml); idempotent. Held messages get the last stamp, or 0."""
        if not self._closed:
            self._drain()
            self._closed = True
            self._release(None)
            self.writer.close()
        return self.writer.out

    def _drain(self) -> None:
        """Take what the subscriptions still hold (received, acknowledged, not yet handed to us).

        A stop (SIGINT/SIGTERM) can come while the executor has not yet served every message
        the writers count as delivered: they go into the bag too, /clock first (stamps).
        """
        subs = list(self._subs.items())
        clock = getattr(self, "_clock_sub", None)
        if clock is not None:
            subs.insert(0, (T.CLOCK, clock))
        subs.sort(key=lambda item: item[0] != T.CLOCK)
        for name, sub in subs:
            for _ in range(10 * self.queue_depth):
                try:
                    with sub.handle:
                        got = take_message(sub, sub.raw)
                except Exception:  # noqa: BLE001 - a destroyed handle or context: nothing more to take
                    break
                if got is None:
                    break
                self._on_raw(name, got[0], got[1])

    @property
    def message_count(self) -> int:
        return self.writer.message_count


def build_arg_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="recorder_node", description="record topics into a rosbag2 MCAP bag")
    add_record_args(p)
    return p


def run(out: str, topics: Sequence[str] | None, ros_args: Sequence[str], duration_s: float | None = None) -> int:
    """Record until SIGINT/SIGTERM (or ``duration_s`` of wall time); the exit code (0 after a clean close)."""
    if duration_s is not None and not (duration_s > 0 and math.isfinite(duration_s)):
        sys.stderr.write(f"error: --duration-s must be a finite number of seconds > 0, got {duration_s}\n")
        return 2

    def body(node: RecorderNode, executor: Any) -> int:
        end = None if duration_s is None else time.monotonic() + duration_s
        while end is None or time.monotonic() < end:
            spin_once(node, executor, 0.5 if end is None else max(0.0, min(0.5, end - time.monotonic())))
        return 0

    def close(node: RecorderNode) -> None:
        path = node.close()  # a DrillTwinError here: one error line, exit 2 (run_node)
        sys.stderr.write(f"recorded {node.message_count} messages to {path}"
                         + (f" ({node.dropped} dropped)" if node.dropped else "") + "\n")

    return run_node(lambda: RecorderNode(Path(out), topics), body=body, on_exit=close,
                    args=["recorder_node", *ros_args])


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    cut = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    # split by hand: rclpy's remove_ros_args would also eat our OLD:=NEW arguments (legacy remaps)
    own, ros_args = argv[1:cut], argv[cut:]
    ns = build_arg_parser().parse_args(own)
    return run(ns.out, ns.topics, ros_args, ns.duration_s)


if __name__ == "__main__":
    sys.exit(main())
