"""Helpers for tests that run real ROS 2 nodes in real processes over DDS on loopback.

Shared by the node tests (test_ros_*.py) and the bag tests. Two halves:

- :class:`NodeProcess`: one node module (``python -m drill_twin.ros.<node>``) in its own
  process and session, with the loopback-only environment, its log in a temp file
  (``.output()``), ``.stop(signal)`` returning the exit code, ``.kill()`` (SIGKILL).
  :func:`start_plant` / :func:`start_controller` build the usual command lines.
- :class:`RosProbe`: a tiny in-process node on its own rclpy context: ``collect(topic)``
  records every message with its wall reception time, ``spin_until(cond, timeout)``
  serves callbacks while waiting (never a blind sleep), ``set_params`` / ``get_params``
  talk to another node's parameter services (no ros2cli here), and
  :class:`ExternalController` answers each ``top_drive/speed`` with one
  ``top_drive/torque_cmd``, like any third-party controller would.

Importing this module imports rclpy into the test process: tests that check a module
stays rclpy-free must run their import in a subprocess.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

__all__ = ["PY", "loopback_env", "ros_value", "NodeProcess", "start_plant", "start_controller", "RosProbe",
           "Collector", "ExternalController", "diagnostics_values", "may_use_fifo"]

PY = sys.executable
# Every timeout in these tests bounds how long a *condition* may take to come true (a node
# on the graph, a sample, a process gone); none checks speed. On a loaded 2-core machine a
# process start alone can take 10 s, so each bound is stretched by this factor. A test that
# passes never waits for a bound; one that fails reports what it waited for.
BOUND_SCALE = float(os.environ.get("DRILL_TWIN_TEST_BOUND_SCALE", "5"))


def loopback_env(extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """os.environ (+ ``extra``) for a child that uses ROS; refuses anything but loopback DDS."""
    env = dict(os.environ)
    env.update(extra or {})
    if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        raise RuntimeError("refusing to start ROS nodes without ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST")
    return env


def ros_value(v: Any) -> str:
    """A Python value as a ``-p name:=value`` literal (floats keep their decimal point)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v) if str(v) else "''"


class NodeProcess:
    """A node in its own process; ``with NodeProcess(...) as p:`` stops it (SIGINT, then SIGKILL) on exit."""

    def __init__(self, module: str, params: Mapping[str, Any] | None = None, *, args: Sequence[str] = (),
                 ros_args: Sequence[str] = (), namespace: str | None = None, env: Mapping[str, str] | None = None,
                 name: str | None = None, cwd: str | os.PathLike[str] | None = None) -> None:
        self.name = name or module.rsplit(".", 1)[-1]
        cmd = [PY, "-m", module, *args, "--ros-args"]
        for k, v in (params or {}).items():
            cmd += ["-p", f"{k}:={ros_value(v)}"]
        cmd += list(ros_args)
        if namespace:
            cmd += ["-r", f"__ns:={namespace}"]
        self.cmd = cmd
        self._log = tempfile.NamedTemporaryFile(prefix=f"{self.name}_", suffix=".log", delete=False)
        # ``cwd``: where the process starts; ``python -m`` imports from there first (with PYTHONPATH
        # in ``env``, a node can run a copy of the package)
        self.proc = subprocess.Popen(cmd, env=loopback_env(env), stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True, cwd=cwd)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait(self, timeout: float) -> int:
        """Wait for the process to exit by itself; its exit code (TimeoutExpired if it does not)."""
        return self.proc.wait(timeout * BOUND_SCALE)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Send ``sig`` and wait; the exit code. Raises TimeoutExpired (after a SIGKILL) on a hang."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                return self.proc.wait(timeout * BOUND_SCALE)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
                raise
        return self.proc.returncode

    def kill(self) -> None:
        """SIGKILL (no clean-up at all, like a crash)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)

    def output(self) -> str:
        self._log.flush()
        return Path(self._log.name).read_text(errors="replace")

    def __enter__(self) -> "NodeProcess":
        return self

    def __exit__(self, *exc: Any) -> None:
        try:
            self.stop(signal.SIGINT, 10.0)
        except subprocess.TimeoutExpired:
            pass
        self._log.close()
        try:
            os.unlink(self._log.name)
        except OSError:
            pass


def start_plant(params: Mapping[str, Any] | None = None, **kw: Any) -> NodeProcess:
    """plant_node in a process; lock-step unless ``params['mode']`` says otherwise."""
    p = {"mode": "lockstep", **(params or {})}  # lock-step: the plant drives its own clock (no use_sim_time)
    kw.setdefault("name", "plant")
    return NodeProcess("drill_twin.ros.plant_node", p, **kw)


def start_controller(params: Mapping[str, Any] | None = None, *, lockstep: bool = True, **kw: Any) -> NodeProcess:
    p = dict(params or {})
    if lockstep:
        p.setdefault("use_sim_time", True)
    kw.setdefault("name", "controller")
    return NodeProcess("drill_twin.ros.controller_node", p, **kw)


# --------------------------------------------------------------------------- in-process
@dataclass
class Collector:
    """Messages of one topic as received: ``msgs`` and their wall reception times ``t`` [s, monotonic]."""

    topic: str
    msgs: list[Any] = field(default_factory=list)
    t: list[float] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.msgs)

    @property
    def data(self) -> list[float]:
        """``.data`` of each message (std_msgs/Float64)."""
        return [m.data for m in self.msgs]

    def _cb(self, msg: Any) -> None:
        self.msgs.append(msg)
        self.t.append(time.monotonic())


class RosProbe:
    """A small node in the test process, on its own context (``with RosProbe() as probe:``)."""

    def __init__(self, name: str = "test_probe", namespace: str | None = None) -> None:
        loopback_env()
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, args=[])
        self.node = Node(name, context=self.context, namespace=namespace or "")
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients: dict[tuple[str, str], Any] = {}

    # -- subscriptions
    def collect(self, topic: str, msg_type: Any = None, depth: int = 10000, reliable: bool = True) -> Collector:
        """Subscribe to ``topic`` (default type std_msgs/Float64) and keep every message."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        c = Collector(topic)
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(msg_type or Float64, topic, c._cb, qos)
        return c

    def spin_until(self, cond: Callable[[], bool], timeout: float, what: str = "condition",
                   procs: Sequence["NodeProcess"] = ()) -> None:
        """Serve callbacks until ``cond()``; AssertionError naming ``what`` (and the tails of
        ``procs``' logs) after ``timeout`` x :data:`BOUND_SCALE` s."""
        bound = timeout * BOUND_SCALE
        deadline = time.monotonic() + bound
        while not cond():
            if time.monotonic() > deadline:
                logs = "".join(f"\n--- {p.name}:\n{p.output()[-3000:]}" for p in procs)
                raise AssertionError(f"timed out after {bound:g} s waiting for {what}{logs}")
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        """Serve callbacks for ``seconds`` (to let a stream flow, not to wait for an event)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.02, max(0.0, end - time.monotonic())))

    def wait_for_publishers(self, topic: str, n: int = 1, timeout: float = 20.0) -> None:
        self.spin_until(lambda: self.node.count_publishers(topic) >= n, timeout, f"{n} publisher(s) of {topic}")

    def wait_for_subscribers(self, topic: str, n: int = 1, timeout: float = 20.0) -> None:
        self.spin_until(lambda: self.node.count_subscribers(topic) >= n, timeout, f"{n} subscriber(s) of {topic}")

    # -- parameters of another node
    def _client(self, node_name: str, srv: str) -> Any:
        from rcl_interfaces.srv import GetParameters, SetParameters

        key = (node_name, srv)
        if key not in self._clients:
            typ = SetParameters if srv == "set_parameters" else GetParameters
            cli = self.node.create_client(typ, f"{node_name}/{srv}")
            self.spin_until(cli.service_is_ready, 20.0, f"service {node_name}/{srv}")
            self._clients[key] = cli
        return self._clients[key]

    def set_params(self, node_name: str, values: Mapping[str, Any], timeout: float = 20.0) -> list[Any]:
        """Set parameters of ``node_name`` (e.g. ``/plant_node``); one SetParametersResult per value."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        cli = self._client(node_name, "set_parameters")
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        fut = cli.call_async(req)
        self.spin_until(fut.done, timeout, f"set_parameters on {node_name}")
        return list(fut.result().results)

    def get_params(self, node_name: str, names: Iterable[str], timeout: float = 20.0) -> dict[str, Any]:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        names = list(names)
        cli = self._client(node_name, "get_parameters")
        fut = cli.call_async(GetParameters.Request(names=names))
        self.spin_until(fut.done, timeout, f"get_parameters on {node_name}")
        return {n: parameter_value_to_python(v) for n, v in zip(names, fut.result().values)}

    def close(self) -> None:
        self.node.destroy_node()
        self.executor.shutdown()
        self._rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> "RosProbe":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class ExternalController:
    """A third-party controller on the probe: one ``torque_cmd`` per ``top_drive/speed``.

    ``law(w_top) -> torque`` [rad/s -> N m] is called once per sample (returning None sends
    no reply, as if it were lost); ``replies`` counts. Replies are held until the writer
    has matched a reader, so the first one isn't lost to discovery.
    """

    def __init__(self, probe: RosProbe, law: Callable[[float], float], namespace_prefix: str = "") -> None:
        from rclpy.event_handler import PublisherEventCallbacks
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        self._Float64 = Float64
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.law = law
        self.replies = 0
        self._held: list[float] = []
        self.pub = probe.node.create_publisher(Float64, f"{namespace_prefix}top_drive/torque_cmd", qos,
                                               event_callbacks=PublisherEventCallbacks(matched=self._on_matched))
        self.sub = probe.node.create_subscription(Float64, f"{namespace_prefix}top_drive/speed", self._on_speed, qos)

    def _on_speed(self, msg: Any) -> None:
        # hold replies until our writer has matched the plant's reader, so the first isn't lost
        u = self.law(msg.data)
        if u is None:  # the law chose not to answer (a test of a lost reply)
            return
        self._held.append(float(u))
        if self.pub.get_subscription_count() > 0:
            self._flush()

    def _on_matched(self, info: Any) -> None:
        if info.current_count > 0:
            self._flush()

    def _flush(self) -> None:
        for u in self._held:
            self.pub.publish(self._Float64(data=u))
            self.replies += 1
        self._held.clear()


def diagnostics_values(collector: Collector, name_contains: str) -> list[dict[str, str]]:
    """Key/value dicts (plus 'level', 'message') of each DiagnosticStatus whose name contains the text."""
    out = []
    for arr in collector.msgs:
        for st in arr.status:
            if name_contains in st.name:
                d = {kv.key: kv.value for kv in st.values}
                d["level"] = str(st.level[0] if isinstance(st.level, (bytes, bytearray)) else st.level)
                d["message"] = st.message
                out.append(d)
    return out


def finite(xs: Iterable[float]) -> bool:
    return all(math.isfinite(x) for x in xs)


def may_use_fifo(priority: int) -> bool:
    """Whether this process may set SCHED_FIFO ``priority`` here: CAP_SYS_NICE in its effective set (root
    in most places, not in every container), or an rtprio limit of at least ``priority``."""
    import resource

    caps = next(line.split()[1] for line in open("/proc/self/status") if line.startswith("CapEff:"))
    cap_sys_nice = 23
    soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    return bool(int(caps, 16) >> cap_sys_nice & 1) or soft == resource.RLIM_INFINITY or soft >= priority
