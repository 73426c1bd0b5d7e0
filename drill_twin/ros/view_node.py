"""``view_node``: the live view of the running twin (``drill-twin view``).

A read-only rclpy node: it subscribes (raw CDR, no re-serialization) to the twin's topics
as they appear on the graph, in any namespace (``dmm/*``, ``top_drive/*`` of type
std_msgs/Float64, ``/diagnostics``, ``/clock``), and hands each message to

- the Foxglove WebSocket server (:mod:`drill_twin.view.foxglove_bridge`, default
  ``127.0.0.1:8765``), bytes untouched, with the ROS 2 schema of the topic;
- the dashboard (:mod:`drill_twin.view.state` + :mod:`drill_twin.view.dashboard`,
  default ``http://127.0.0.1:8080/``), decoded.

The dashboard's topics (``dmm/*``, ``top_drive/speed``, ``/diagnostics``, ``/clock``)
are always read, and those of the watched namespace (``--namespace``, else the root) are
subscribed at start-up, before the twin exists, so that a plant started after the view
matches them in its handshake and the view sees the run from step 0. The other
``top_drive/*`` topics (``torque``, ``torque_cmd``) are read only while a Foxglove client
is subscribed to them. QoS: ``dmm/*``, ``/clock`` (the dashboard's time base) and
``/diagnostics`` reliable (every sample, in order); the control-path streams
(``top_drive/*``) best effort, so a busy view never costs the lock-step's round trip an
acknowledgement or a resend.

It never publishes: no rosout, no parameter services, and rclpy's ``/parameter_events``
publisher is destroyed as the node is built (the node has no publisher at all). It
binds loopback unless ``--host`` says otherwise, and prints a ``warning:`` line when it
does. It lowers its own CPU priority (``--nice``, default 10) so a busy machine serves
the plant first.
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import sys
import time
from typing import Any, Callable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64

from ..cli.view import add_view_args
from ..errors import ConfigError, DrillTwinError
from ..view.cdr import CdrError, clock_ns, float64_data
from ..view.state import StatusRecord, TwinView, split_topic
from .. import topics
from .common import DIAGNOSTICS_QOS, run_node

__all__ = ["ViewNode", "wanted_topic", "is_loopback", "main"]

_TYPES = {topics.FLOAT64: Float64, "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
          "rosgraph_msgs/msg/Clock": ClockMsg}
# the lazily read streams (a Foxglove client asked for them): best effort, shallow
_LAZY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
_FAST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
# the DMM streams and /clock: reliable, and deep (20 s of a 50 Hz stream) so that a view
# starved of CPU for a while (it runs niced) catches up instead of losing samples
_DEEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def wanted_topic(name: str, types: Sequence[str], namespace: str | None = None) -> tuple[str, str, bool] | None:
    """(type, role, always) when the view reads ``name``, else None.

    role: 'float' (a dashboard Float64), 'other' (a Float64 only for Foxglove),
    'diag', 'clock'. ``namespace`` restricts dmm/* and top_drive/* to one twin.
    """
    if name == topics.DIAGNOSTICS and "diagnostic_msgs/msg/DiagnosticArray" in types:
        return "diagnostic_msgs/msg/DiagnosticArray", "diag", True
    if name == topics.CLOCK and "rosgraph_msgs/msg/Clock" in types:
        return "rosgraph_msgs/msg/Clock", "clock", True
    if topics.FLOAT64 not in types:
        return None
    parts = name.strip("/").split("/")
    if len(parts) < 2 or parts[-2] not in ("dmm", "top_drive"):
        return None
    ns = "/" + "/".join(parts[:-2]) if len(parts) > 2 else ""
    if namespace is not None and ns != namespace:
        return None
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
                 discover_period_s: float = 0.5, node_name: str = "view") -> None:
        super().__init__(node_name, enable_rosout=False, start_parameter_services=False)
        # read-only: rclpy always creates a /parameter_events publisher; this node has none
        if self._parameter_event_publisher is not None:
            self.destroy_publisher(self._parameter_event_publisher)
            self._parameter_event_publisher = None
        self.view, self.bridge, self.ns_filter = view, bridge, namespace
        self.subs: dict[str, Any] = {}
        self._lazy: dict[str, str] = {}  # topic -> type, advertised, read while a client wants it
        self.bad_messages = 0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        base = namespace or ""
        for rel in (topics.BIT_SPEED, topics.TOB, topics.WOB, topics.TOP_SPEED):
            self._add(f"{base}/{rel}", topics.FLOAT64, "float")
        self._add(topics.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", "diag")
        self._add(topics.CLOCK, "rosgraph_msgs/msg/Clock", "clock")
        self.create_timer(discover_period_s, self.discover, clock=self._steady)
        self.discover()

    def _add(self, name: str, msgtype: str, role: str) -> None:
        if self.bridge is not None:
            self.bridge.add_topic(name, msgtype)
        self._subscribe(name, msgtype, role)

    def discover(self) -> None:
        """Subscribe to new twin topics; read lazy ones only while a Foxglove client wants them."""
        for name, types in self.get_topic_names_and_types():
            w = wanted_topic(name, types, self.ns_filter)
            if w is None or name in self.subs or name in self._lazy:
                continue
            msgtype, role, always = w
            if always:
                self._add(name, msgtype, role)
            elif self.bridge is not None:
                self.bridge.add_topic(name, msgtype)
                self._lazy[name] = msgtype
        if self.bridge is not None:
            for name, msgtype in self._lazy.items():
                wants = self.bridge.wants(name)
                if wants and name not in self.subs:
                    self._subscribe(name, msgtype, "other", _LAZY_QOS)
                elif not wants and name in self.subs:
                    self.destroy_subscription(self.subs.pop(name))

    def _subscribe(self, name: str, msgtype: str, role: str, qos: QoSProfile | None = None) -> None:
        if qos is None:
            fast = name.split("/")[-2:-1] == ["top_drive"]
            qos = _FAST_QOS if fast else DIAGNOSTICS_QOS if role == "diag" else _DEEP_QOS
        self.subs[name] = self.create_subscription(_TYPES[msgtype], name, self._callback(name, role), qos, raw=True)

    def _callback(self, name: str, role: str) -> Callable[[bytes], None]:
        view, bridge = self.view, self.bridge
        mono, wall_ns = time.monotonic, time.time_ns

        def cb(data: bytes, info: Any) -> None:  # two parameters: rclpy passes the MessageInfo
            now = mono()
            if bridge is not None:
                # log time = when the twin published it (DDS source timestamp), so the rate cap
                # sees the twin's rate, not a burst of backlog after the view was starved of CPU
                src = int(info.get("source_timestamp", 0)) if isinstance(info, dict) else 0
                bridge.log(name, data, src or wall_ns())
            try:
                if role == "float":
                    view.on_float(name, float64_data(data), now)
                elif role == "clock":
                    view.on_clock(clock_ns(data), now)
                elif role == "diag":
                    arr = deserialize_message(data, DiagnosticArray)
                    view.on_diagnostics([StatusRecord(s.name, _level(s.level), s.message, s.hardware_id,
                                                      {kv.key: kv.value for kv in s.values}) for s in arr.status], now)
            except Exception as err:  # a bad message never stops the view (CdrError, a broken diagnostics array)
                self.bad_messages += 1
                self.get_logger().warning(f"ignored a message on {name} that does not decode: {err}",
                                          throttle_duration_sec=5.0)

        return cb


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
    if ns.nice:
        try:
            os.nice(int(ns.nice))
        except OSError:
            pass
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
    from ..cli import OneLineParser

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
