"""``view_node``: the live view of the running twin (``drill-twin view``).

A read-only rclpy node. A plant of this project publishes ``twin/monitor`` while anyone
subscribes: every control step's top speed and torque and every DMM sample, with their
sim and wall times, batched every 50 ms of wall time (``monitor_period_s``). The view reads
a twin from that stream alone, about 20 messages a second whatever the twin's speed,
instead of thousands of single samples on the lock-step round trip (measured: a reader
of dmm/*, top_drive/speed and /clock that never even takes a message slows a 15x lock-step
twin by a quarter; ``benchmarks/bench_view.py``). From the batches it feeds

- the Foxglove WebSocket server (:mod:`drill_twin.view.foxglove_bridge`, default
  ``127.0.0.1:8765``): ``dmm/*``, ``top_drive/speed`` and ``top_drive/torque`` as the
  ROS 2 CDR of std_msgs/Float64 (the bytes a subscriber of those topics gets), with the
  ROS 2 schema;
- the dashboard (:mod:`drill_twin.view.state` + :mod:`drill_twin.view.dashboard`,
  default ``http://127.0.0.1:8080/``), with the plant's sim time as the time axis.

An ``estimator_node``'s ``estimate/*`` (optional: nothing waits for them) are read from their
topics whenever they exist (the watched namespace's are subscribed at start-up), and go to both:
the dashboard draws the estimate over the DMM (or alone, on a rig without one), Foxglove gets
the topics as received. They cost the estimator a reader each, never the plant.

A twin without a monitor (a bag being played, another project's plant) is read from its
single topics (``dmm/*``, ``top_drive/speed``, ``/clock`` as the time base), as they
appear on the graph, in any namespace; the watched namespace's (``--namespace``, else the
root) ``dmm/*`` and monitor are subscribed at start-up, before the twin exists, so that a
plant started after the view matches them in its handshake and the view sees the run from
step 0 (a twin's ``dmm/*`` readers are dropped once its monitor delivers its first batch: a
plant has a monitor before its handshake and sends no batch before its first step, so a plant
told to await ``view_reader`` (its reader of ``dmm/bit_speed``) finds it). The
control-rate topics (``top_drive/speed``, ``/clock``) are read only for a twin seen without
a monitor for a second: a reader added and dropped on a starting plant's round trip could
make the plant take it for its controller's. Any other topic
(``top_drive/torque_cmd``, ``/clock`` of a monitored twin) is read only while a Foxglove
client is subscribed to it: that costs the plant what any reader of it costs.

Cheap by design: the subscriptions live on a second node that is never spun, so no message
wakes the view's Python; a steady timer (``drain_hz``, 50 Hz) takes whatever arrived on each
of them in one go (raw CDR). QoS: the monitor and ``/diagnostics`` reliable; the single
streams best effort (a viewer never costs the plant an acknowledgement, a heartbeat or a
resend) with deep reader queues.

It never publishes: no rosout, no parameter services, and rclpy's ``/parameter_events``
publisher is destroyed as the node is built (the node has no publisher at all). It
binds loopback unless ``--host`` says otherwise, and prints a ``warning:`` line when it
does. It lowers its own CPU priority (``--cpu-priority``, default ``idle``: Linux
SCHED_IDLE, see :func:`lower_priority`) so that a busy machine serves the plant first.
"""

from __future__ import annotations

import argparse
import ipaddress
import math
import os
import struct
import sys
import time
from typing import Any, Callable, Sequence

from numpy.typing import NDArray

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, Float64MultiArray

from .args import OneLineParser, add_view_args
from .compat import drop_parameter_event_publisher, take_message
from ..errors import ConfigError, DrillTwinError
from ..view.cdr import CdrError, clock_ns, float64_data
from ..view.state import StatusRecord, TwinView, split_estimate, split_topic
from .. import topics
from .common import DIAGNOSTICS_QOS, MONITOR_QOS, run_node

__all__ = ["ViewNode", "wanted_topic", "is_loopback", "monitor_rows", "lower_priority", "main"]

_TYPES = {topics.FLOAT64: Float64, "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
          "rosgraph_msgs/msg/Clock": ClockMsg, topics.MONITOR_TYPE: Float64MultiArray}
# best effort throughout (the plant never waits on, or resends to, a viewer); deep enough for
# 20 s of a 50 Hz stream at real time, or a drain period at many times real time
_LAZY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
_STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
DRAIN_HZ = 50.0  # how often the view takes what arrived

def wanted_topic(name: str, types: Sequence[str], namespace: str | None = None) -> tuple[str, str, bool] | None:
    """(type, role, always) when the view reads ``name``, else None.

    role: 'float' (a dashboard Float64), 'estimate' (an estimator's ``estimate/*``: the
    dashboard and Foxglove), 'other' (a Float64 only for Foxglove), 'diag', 'clock',
    'monitor' (a plant's twin/monitor batches). ``namespace`` restricts dmm/*, top_drive/*
    and estimate/* to one twin.
    """
    if name == topics.DIAGNOSTICS and "diagnostic_msgs/msg/DiagnosticArray" in types:
        return "diagnostic_msgs/msg/DiagnosticArray", "diag", True
    if name == topics.CLOCK and "rosgraph_msgs/msg/Clock" in types:
        return "rosgraph_msgs/msg/Clock", "clock", True
    if (name == "/" + topics.MONITOR or name.endswith("/" + topics.MONITOR)) and topics.MONITOR_TYPE in types:
        ns = name[: -len(topics.MONITOR) - 1]
        return (topics.MONITOR_TYPE, "monitor", True) if namespace is None or ns == namespace else None
    if topics.FLOAT64 not in types:
        return None
    parts = name.strip("/").split("/")
    if len(parts) < 2 or parts[-2] not in ("dmm", "top_drive", "estimate"):
        return None
    ns = "/" + "/".join(parts[:-2]) if len(parts) > 2 else ""
    if namespace is not None and ns != namespace:
        return None
    if split_estimate(name) is not None:
        return topics.FLOAT64, "estimate", True
    if parts[-2] == "estimate":
        return None  # not one of the estimator's topics
    if split_topic(name) is not None:
        return topics.FLOAT64, "float", True
    return topics.FLOAT64, "other", False


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class ViewNode(Node):
    """Subscribes to the twin's topics as they appear; forwards to ``bridge`` and ``view``."""

    def __init__(self, view: TwinView, bridge: Any | None, namespace: str | None = None,
                 discover_period_s: float = 0.5, node_name: str = "view", drain_hz: float = DRAIN_HZ) -> None:
        super().__init__(node_name, enable_rosout=False, start_parameter_services=False)
        _no_publisher(self)
        # the subscriptions' node: never added to an executor, drained by the timer below
        self.reader = Node(f"{node_name}_reader", context=self.context, enable_rosout=False,
                           start_parameter_services=False)
        _no_publisher(self.reader)
        self.view, self.bridge, self.ns_filter = view, bridge, namespace
        self.subs: dict[str, Any] = {}
        self._handlers: dict[str, Callable[[bytes, Any], None]] = {}
        self._mono_minus_wall = time.monotonic() - time.time()
        self._known: dict[str, tuple[str, str]] = {}  # topic -> (type, role), every one the view may read
        self.monitored: set[str] = set()  # namespaces whose plant publishes twin/monitor
        self._fed: set[str] = set()  # namespaces whose monitor channels are advertised to Foxglove
        self._fed_at: dict[str, float] = {}  # namespace -> arrival of its last monitor batch [monotonic s]
        self._unmonitored_since: dict[str, float] = {}  # namespace -> when it was first seen without a monitor
        self._monitored_since: dict[str, float] = {}  # namespace -> when its monitor was first seen [monotonic s]
        self._batch_at: dict[str, float] = {}  # namespace -> arrival of its last monitor batch [monotonic s]
        self.bad_messages = 0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        base = namespace or ""
        # before the twin exists: a plant started after the view matches these in its handshake
        self._know(f"{base}/{topics.MONITOR}", topics.MONITOR_TYPE, "monitor")
        for rel in (topics.BIT_SPEED, topics.TOB, topics.WOB):
            self._know(f"{base}/{rel}", topics.FLOAT64, "float")
        for rel in topics.ESTIMATE_TOPICS:  # an estimator started later matches these too
            self._know(f"{base}/{rel}", topics.FLOAT64, "estimate")
        self._know(topics.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", "diag")
        self._know(topics.CLOCK, "rosgraph_msgs/msg/Clock", "clock")  # known; read once a twin needs it
        self.create_timer(discover_period_s, self.discover, clock=self._steady)
        self.create_timer(1.0 / drain_hz, self.drain, clock=self._steady)
        self.discover()

    def drain(self) -> int:
        """Take and handle every message that arrived on each subscription; how many."""
        n = 0
        self._mono_minus_wall = time.monotonic() - time.time()
        for name, sub in list(self.subs.items()):
            handle = self._handlers[name]
            try:
                with sub.handle:
                    while True:
                        got = take_message(sub, True)
                        if got is None:
                            break
                        handle(got[0], got[1])
                        n += 1
            except InvalidHandle:  # destroyed meanwhile (a lazy topic nobody watches any more)
                continue
        return n

    def destroy_node(self) -> None:
        self.reader.destroy_node()
        super().destroy_node()

    def _know(self, name: str, msgtype: str, role: str) -> None:
        if name in self._known:
            return
        self._known[name] = (msgtype, role)
        if self.bridge is not None and role != "monitor":
            self.bridge.add_topic(name, msgtype)

    def discover(self) -> None:
        """Learn new twin topics, then read exactly the ones needed now.

        A twin whose plant publishes ``twin/monitor`` is read from it alone (its dmm/* and
        top_drive/{speed,torque} reach Foxglove from the batches); the single topics are read
        for twins without one (a bag being played, another writer), ``/clock`` while such a
        twin may need it as its time base, and any other topic only while a Foxglove client
        is subscribed to it.
        """
        for name, types in self.get_topic_names_and_types():
            w = wanted_topic(name, types, self.ns_filter)
            if w is not None:
                self._know(name, w[0], w[1])
        self.monitored = {name[: -len(topics.MONITOR) - 1] for name, (_, role) in self._known.items()
                          if role == "monitor" and self.reader.count_publishers(name) > 0}
        now = time.monotonic()
        for ns in {_ns_of(name) for name, (_, role) in self._known.items() if role == "float"}:
            if ns in self.monitored:
                self._unmonitored_since.pop(ns, None)
            else:
                self._unmonitored_since.setdefault(ns, now)
        for ns in self.monitored:
            self._monitored_since.setdefault(ns, now)
        for ns in set(self._monitored_since) - self.monitored:
            del self._monitored_since[ns]
        # a monitored twin whose monitor has delivered a batch since it appeared: its plant is stepping, the
        # batches carry its dmm/* (until then a starting plant may be awaiting this view's dmm/bit_speed reader)
        fed = {ns for ns, t0 in self._monitored_since.items() if self._batch_at.get(ns, -math.inf) >= t0}
        # a twin without a monitor for a whole second (its plant's monitor, discovered with its other
        # topics, would be known by then): only such a twin's control-rate topics (top_drive/speed,
        # /clock) are read, so that the view never adds and drops a reader on a starting plant's round trip
        settled = {ns for ns, t0 in self._unmonitored_since.items() if now - t0 >= 1.0}
        for name, (msgtype, role) in self._known.items():
            if role in ("monitor", "diag", "estimate"):
                want = True
            elif role == "float":
                ns = _ns_of(name)
                if name.endswith("/" + topics.TOP_SPEED):
                    want = ns not in self.monitored and ns in settled
                else:
                    want = ns not in fed
            elif role == "clock":
                want = bool(settled) or self._client_wants(name)
            else:  # 'other': Foxglove only (top_drive/torque of a monitored twin comes from its batches)
                want = self._client_wants(name) and not (
                    name.endswith("/" + topics.TOP_TORQUE) and _ns_of(name) in self.monitored)
            if want and name not in self.subs:
                self._subscribe(name, msgtype, role, _LAZY_QOS if role == "other" else None)
            elif not want and name in self.subs:
                self.reader.destroy_subscription(self.subs.pop(name))
                self._handlers.pop(name, None)

    def _client_wants(self, name: str) -> bool:
        return self.bridge is not None and self.bridge.wants(name)

    def _subscribe(self, name: str, msgtype: str, role: str, qos: QoSProfile | None = None) -> None:
        if qos is None:
            qos = DIAGNOSTICS_QOS if role == "diag" else MONITOR_QOS if role == "monitor" else _STREAM_QOS
        self._handlers[name] = self._callback(name, role)
        # the callback is never called by an executor (this node is not spun): drain() takes
        self.subs[name] = self.reader.create_subscription(_TYPES[msgtype], name, _never, qos, raw=True)

    def _callback(self, name: str, role: str) -> Callable[[bytes], None]:
        view, bridge = self.view, self.bridge
        mono, wall_ns = time.monotonic, time.time_ns

        fed_by_monitor = any(name.endswith("/" + rel) for rel in _MONITOR_FEEDS)

        def cb(data: bytes, info: Any) -> None:  # (CDR bytes, rclpy's MessageInfo dict)
            d = info if isinstance(info, dict) else {}
            # arrival = when DDS received it (a drain takes many at once), on the monotonic clock
            rx = int(d.get("received_timestamp", 0))
            now = rx * 1e-9 + self._mono_minus_wall if rx else mono()
            src = int(d.get("source_timestamp", 0))  # when the writer published it [ns since the epoch]
            if bridge is not None and not (fed_by_monitor and now - self._fed_at.get(_ns_of(name), -1e9) < 2.0):
                # (while a twin's monitor delivers, its dmm/* and top_drive/{speed,torque} reach Foxglove from
                # the batches; 2 s after its last batch, from the topics again: a bag played where it ran)
                # log time = when the twin published it (DDS source timestamp), so the rate cap
                # sees the twin's rate, not a burst of backlog after the view was starved of CPU
                bridge.log(name, data, src or wall_ns())
            try:
                if role == "float":
                    view.on_float(name, float64_data(data), now, src * 1e-9 if src else None)
                elif role == "estimate":
                    view.on_estimate(name, float64_data(data), now, src * 1e-9 if src else None)
                elif role == "clock":
                    view.on_clock(clock_ns(data), now)
                elif role == "monitor":
                    self._on_monitor(name[: -len(topics.MONITOR) - 1], data, now)
                elif role == "diag":
                    arr = deserialize_message(data, DiagnosticArray)
                    view.on_diagnostics([StatusRecord(s.name, _level(s.level), s.message, s.hardware_id,
                                                      {kv.key: kv.value for kv in s.values}) for s in arr.status], now)
            except Exception as err:  # a bad message never stops the view (CdrError, a broken diagnostics array)
                self.bad_messages += 1
                self.get_logger().warning(f"ignored a message on {name} that does not decode: {err}",
                                          throttle_duration_sec=5.0)

        return cb

    def _on_monitor(self, ns: str, data: bytes, now: float) -> None:
        """One twin/monitor batch: the dashboard's DMM rows, and the Foxglove channels it carries."""
        a = monitor_rows(data)
        if not len(a):
            return
        self._batch_at[ns] = now
        t, wall, top, torque, bit, tob, wob = a.T
        dmm = ~np.isnan(bit)
        # (the step's wall time last: the estimate, stamped by its own writer, is placed against it)
        self.view.on_monitor(ns, zip(t[dmm].tolist(), bit[dmm].tolist(), top[dmm].tolist(), tob[dmm].tolist(),
                                     wob[dmm].tolist(), wall[dmm].tolist()), now)
        bridge = self.bridge
        if bridge is None:
            return
        self._fed_at[ns] = now
        feeds = tuple(zip(_MONITOR_FEEDS, (bit, tob, wob, top, torque), (dmm, dmm, dmm, None, None)))
        if ns not in self._fed:
            for rel, _, _ in feeds:
                bridge.add_topic(f"{ns}/{rel}", topics.FLOAT64)
            self._fed.add(ns)
        log_ns = (wall * 1e9).astype(np.int64)  # the step's wall time, just before the plant published it
        for rel, col, sel in feeds:
            name = f"{ns}/{rel}"
            if not bridge.wants(name):
                continue
            vals, stamps = (col, log_ns) if sel is None else (col[sel], log_ns[sel])
            # samples the topic itself already delivered before the monitor took over are not sent twice
            after = bridge.last_log_ns.get(name, 0)
            for v, st in zip(vals.tolist(), stamps.tolist()):
                if st > after:
                    bridge.log(name, _f64_cdr(v), st)


def lower_priority(priority: str) -> str:
    """Lower this process's CPU priority ('idle': SCHED_IDLE, 'low': nice 10); what it got.

    SCHED_IDLE (Linux) is the policy for work that must never delay anything else: the view
    runs on the CPU time the plant and the controller leave, and a plant or controller that
    wakes up preempts it at once. Where it is not available the view falls back to nice 10.
    """
    if priority == "normal":
        return "normal"
    if priority == "idle" and hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_IDLE"):
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
            return "idle"
        except OSError:
            pass
    try:
        os.nice(10)
        return "low"
    except OSError:
        return "normal"


def _never(*_: Any) -> None:  # the reader node is never spun
    raise AssertionError("the view's reader node must not be spun")


def _no_publisher(node: Node) -> None:
    """Read-only: rclpy always creates a /parameter_events publisher; the view has none."""
    drop_parameter_event_publisher(node)


def _ns_of(name: str) -> str:
    """``'/rig1/dmm/bit_speed'`` -> ``'/rig1'``; ``'/dmm/bit_speed'`` -> ``''``."""
    parts = name.strip("/").split("/")
    return "/" + "/".join(parts[:-2]) if len(parts) > 2 else ""


_F64 = struct.Struct("<d")
# the topics a twin's twin/monitor batches carry (Foxglove gets them from there)
_MONITOR_FEEDS = (topics.BIT_SPEED, topics.TOB, topics.WOB, topics.TOP_SPEED, topics.TOP_TORQUE)


def _f64_cdr(v: float) -> bytes:
    """The CDR of a std_msgs/Float64 (little endian), as rclpy serializes it."""
    return b"\x00\x01\x00\x00" + _F64.pack(v)


def monitor_rows(data: bytes) -> NDArray[np.float64]:
    """A serialized twin/monitor batch as a (rows, len(MONITOR_COLUMNS)) array; CdrError when it is not one."""
    try:
        m = deserialize_message(data, Float64MultiArray)
    except Exception as err:  # noqa: BLE001 - whatever the deserializer raises for foreign bytes
        raise CdrError(f"not a {topics.MONITOR_TYPE}: {err}") from err
    cols = topics.MONITOR_COLUMNS
    if len(m.layout.dim) != 2 or m.layout.dim[1].label != ",".join(cols) or len(m.data) % len(cols):
        raise CdrError(f"a {topics.MONITOR} batch must have the columns {','.join(cols)}")
    return np.frombuffer(m.data, dtype=np.float64).reshape(-1, len(cols)) if len(m.data) else np.zeros((0, len(cols)))


def _level(v: Any) -> int:
    return v[0] if isinstance(v, (bytes, bytearray)) else int(v)


def _check_port(flag: str, v: int) -> None:
    if not 0 <= v <= 65535:
        raise ConfigError(f"{flag} must be a TCP port in 0..65535, got {v}")


def run(ns: argparse.Namespace, ros_args: Sequence[str]) -> int:
    """Start the servers, then spin the node until Ctrl-C / SIGTERM; exit code."""
    from ..view.dashboard import DashboardServer
    from ..view.foxglove_bridge import FoxgloveBridge

    _check_port("--foxglove-port", ns.foxglove_port)
    _check_port("--http-port", ns.http_port)
    if not ns.stale_s > 0:
        raise ConfigError(f"--stale-s must be > 0 s, got {ns.stale_s}")
    namespace = None
    if ns.namespace:
        namespace = "/" + ns.namespace.strip("/")
        namespace = "" if namespace == "/" else namespace
    if ns.write_layout:
        from pathlib import Path

        from ..view.layout import layout_json

        try:
            Path(ns.write_layout).write_text(layout_json(namespace or ""))
        except OSError as err:
            raise DrillTwinError(f"cannot write the layout to {ns.write_layout}: {err.strerror or err}") from err
        sys.stdout.write(f"wrote the Foxglove layout for {namespace or '/'} to {ns.write_layout}\n")
        return 0
    lower_priority(ns.cpu_priority)
    view = TwinView(stale_s=ns.stale_s)
    bridge = dash = None
    out = sys.stdout
    try:
        if not ns.no_foxglove:
            if not ns.max_rate_hz >= 0:
                raise ConfigError(f"--max-rate-hz must be >= 0 (0: every message), got {ns.max_rate_hz}")
            bridge = FoxgloveBridge(ns.host, ns.foxglove_port, max_rate_hz=ns.max_rate_hz)
            out.write(f"view: Foxglove WebSocket {bridge.url} (Foxglove app: Open connection > Foxglove WebSocket; "
                      f"layout config/foxglove_layout.json)\n")
        if not ns.no_dashboard:
            dash = DashboardServer(view, ns.host, ns.http_port)
            try:
                dash.start()
            except OSError as err:
                raise DrillTwinError(f"cannot serve the dashboard on {ns.host}:{ns.http_port}: {err.strerror or err} "
                                     f"(choose another --http-port)") from err
            out.write(f"view: dashboard {dash.url}\n")
        if not is_loopback(ns.host):
            ports = ", ".join(str(p) for p in ((bridge.port if bridge else None), (dash.port if dash else None)) if p)
            out.write(f"warning: view: bound to {ns.host}, not loopback: anyone who can reach this machine on "
                      f"port(s) {ports} can watch the twin (--host 127.0.0.1 keeps it local)\n")
        out.flush()

        def build() -> ViewNode:
            node = ViewNode(view, bridge, namespace)  # its subscriptions exist: a twin started now matches them
            out.write(f"view: read-only (publishes nothing on the ROS graph); watching "
                      f"{'namespace ' + (namespace or '/') if namespace is not None else 'every twin on the graph'}\n")
            out.flush()
            return node

        return run_node(build, args=["view_node", *ros_args])
    except KeyboardInterrupt:  # Ctrl-C before rclpy's own handler was in place
        return 0
    finally:
        if dash is not None:
            dash.stop()
        if bridge is not None:
            bridge.stop()


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    cut = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    own, ros_args = argv[1:cut], argv[cut:]

    p = OneLineParser(prog="view_node", description="live view of the running twin (Foxglove + dashboard)")
    add_view_args(p)
    a = p.parse_args(own)
    try:
        return run(a, ros_args)
    except DrillTwinError as err:
        sys.stderr.write(f"error: {err}\n")
        return 2


if __name__ == "__main__":
    sys.exit(main())
