"""What the twin's nodes share: QoS profiles, parameters from the one schema, diagnostics,
period statistics and the clean-shutdown entry point.

Parameters are declared from :data:`drill_twin.params.PARAMS` with a
``ParameterDescriptor`` each (description with the unit, ``FloatingPointRange`` /
``IntegerRange``, ``read_only``), so rclpy itself rejects out-of-range values; the
node's live values are turned into the core configuration with
:func:`drill_twin.config.twin_config`, exactly as the CLIs do with ``--config``.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
from collections import deque
from contextlib import contextmanager
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..config import TwinConfig, twin_config
from ..errors import ConfigError, DrillTwinError, SchedulingError
from ..params import PARAMS_BY_NAME, ParamSpec
from ..runtime.rtsched import set_fifo_priority
from .transport import use_twin_profile

__all__ = [
    "CONTROL_QOS",
    "DMM_QOS",
    "CLOCK_QOS",
    "DIAGNOSTICS_QOS",
    "MONITOR_QOS",
    "NodeParam",
    "declare_schema_params",
    "declare_node_params",
    "live_values",
    "build_config",
    "reject",
    "accept",
    "finite_float",
    "PeriodStats",
    "diag_status",
    "diag_array",
    "spin_once",
    "shutdown_as_external",
    "run_node",
    "RT_PRIORITY_PARAM",
    "apply_rt_priority",
]

# Lock-step is one request (top_drive/speed) and one reply (top_drive/torque_cmd) per
# control period: reliable, so no sample is dropped on loopback. Keep-last never blocks the
# plant, but a reliable writer forgets a sample that a slow reader (a recorder on a loaded
# machine, ~10x real time in lock-step) has not acknowledged once ``depth`` newer ones are
# out: depth 5000 is 5 s of slack at the 1000 messages/s of a fast lock-step twin (measured:
# depth 100 and /clock's 10 lost 0.1-0.6 % of a 150 s demo's samples at load ~3).
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
# The downhole stream: reliable too (a twin should record every sample), same depth.
DMM_QOS = CONTROL_QOS
# /clock: reliable keep-last, as deep; rclpy's time source subscribes best effort, which matches.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.RELIABLE)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
# twin/monitor (batches for viewers, ~20 a second): reliable, and transient-local with 10 s of batches,
# so that a view that joins late (discovery takes up to seconds) still gets the run from its start
MONITOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


# --------------------------------------------------------------------------- parameters
# A node-specific parameter (not in the shared schema) is declared like the schema's.
NodeParam = ParamSpec


def _descriptor(spec: ParamSpec, read_only: bool) -> ParameterDescriptor:
    unit = f" [{spec.unit}]" if spec.unit else ""
    choices = f" (one of: {', '.join(spec.choices)})" if spec.choices else ""
    d = ParameterDescriptor(description=f"{spec.description}{unit}{choices}", read_only=read_only)
    if spec.choices:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    if spec.min is not None and spec.max is not None:
        if isinstance(spec.default, bool):
            pass
        elif isinstance(spec.default, int):
            d.integer_range = [IntegerRange(from_value=int(spec.min), to_value=int(spec.max), step=0)]
        elif isinstance(spec.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.min), to_value=float(spec.max), step=0.0)]
    return d


def _declare(node: Node, spec: ParamSpec, read_only: bool) -> None:
    try:
        node.declare_parameter(spec.name, spec.default, _descriptor(spec, read_only))
    except Exception as err:  # rclpy's InvalidParameterTypeException / InvalidParameterValueException
        kind = type(spec.default).__name__
        hint = " (write e.g. 200.0, not 200)" if isinstance(spec.default, float) else ""
        rng = f" in [{spec.min}, {spec.max}] {spec.unit}" if spec.min is not None else ""
        raise ConfigError(f"{node.get_name()}: parameter '{spec.name}' must be a {kind}{rng}{hint}: {err}") from err


def declare_schema_params(node: Node, names: Iterable[str], runtime: Iterable[str] = ()) -> None:
    """Declare the named schema parameters on ``node``.

    A parameter is read-only on this node when the schema says so or when it is not in
    ``runtime`` (the node cannot apply a change of it while running: restart to change it).
    """
    runtime = set(runtime)
    for name in names:
        spec = PARAMS_BY_NAME[name]
        _declare(node, spec, spec.read_only or name not in runtime)


# plant_node and controller_node: their share of the machine in real time (runtime.rtsched)
RT_PRIORITY_PARAM = ParamSpec("rt_priority", 0, "real time: every thread of the node on SCHED_FIFO at this priority "
                              "(1-99; needs root, CAP_SYS_NICE or an rtprio limit: a warning where not permitted, "
                              "and the normal policy); 0 = the normal policy. Ignored on sim time", "-", 0, 99,
                              read_only=True)


def apply_rt_priority(node: Node, realtime: bool) -> int:
    """Set the node's ``rt_priority`` (SCHED_FIFO, every thread of the process) when it runs in real
    time; logs what it did, warns where the policy is not permitted. The priority applied (0: none)."""
    prio = int(node.get_parameter(RT_PRIORITY_PARAM.name).value)
    if prio == 0:
        return 0
    if not realtime:
        node.get_logger().warning(f"rt_priority {prio} ignored: the node runs on sim time (lock-step paces nothing "
                                  "on the wall clock)")
        return 0
    try:
        n = set_fifo_priority(prio)
    except SchedulingError as err:
        node.get_logger().warning(f"rt_priority: {err}; running at the normal policy")
        return 0
    node.get_logger().info(f"real time on SCHED_FIFO {prio} ({n} threads)")
    return prio


def declare_node_params(node: Node, params: Sequence[NodeParam]) -> None:
    for p in params:
        _declare(node, p, p.read_only)


def live_values(node: Node, names: Iterable[str], updates: Sequence[Parameter] = ()) -> dict[str, Any]:
    """The node's current values of ``names`` as a flat dict, with pending ``updates`` applied."""
    out = {n: node.get_parameter(n).value for n in names}
    for p in updates:
        if p.name in out:
            out[p.name] = p.value
    return out


def build_config(values: Mapping[str, Any]) -> TwinConfig:
    """The core configuration from flat parameter values (the same path as ``--config``)."""
    return twin_config(values)


def reject(reason: str) -> SetParametersResult:
    return SetParametersResult(successful=False, reason=reason)


def accept() -> SetParametersResult:
    return SetParametersResult(successful=True, reason="")


def finite_float(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


# --------------------------------------------------------------------------- statistics
class PeriodStats:
    """Wall-clock period statistics of a periodic event stream (the 50 Hz DMM stream).

    ``mark(t_s)`` at each event; jitter = |interval - nominal|; a *missed period* is an
    interval longer than 1.5 nominal periods (it counts the periods skipped); the last
    ``window`` intervals are kept for the percentiles.
    """

    def __init__(self, nominal_s: float, window: int = 3000) -> None:
        self.nominal_s = float(nominal_s)
        self._iv: deque[float] = deque(maxlen=window)
        self._last: float | None = None
        self.count = 0
        self.missed = 0
        self.max_gap_periods = 0.0

    def mark(self, t_s: float) -> None:
        if self._last is not None:
            iv = t_s - self._last
            self._iv.append(iv)
            gap = iv / self.nominal_s
            self.max_gap_periods = max(self.max_gap_periods, gap)
            if gap > 1.5:
                self.missed += int(round(gap)) - 1
        self._last = t_s
        self.count += 1

    @property
    def last_interval_s(self) -> float | None:
        """The latest interval [s], None before the second event."""
        return self._iv[-1] if self._iv else None

    def reset_origin(self) -> None:
        """Forget the last event (after a deliberate pause) without losing the statistics."""
        self._last = None

    def jitter_ms(self) -> tuple[float, float, float]:
        """(p50, p99, max) of |interval - nominal| [ms] over the window; zeros when empty."""
        if not self._iv:
            return 0.0, 0.0, 0.0
        j = np.abs(np.asarray(self._iv) - self.nominal_s) * 1e3
        return float(np.percentile(j, 50)), float(np.percentile(j, 99)), float(j.max())


# --------------------------------------------------------------------------- diagnostics
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def diag_status(name: str, level: bytes | int, message: str, values: Mapping[str, Any], hardware_id: str = "drill_twin") -> DiagnosticStatus:
    lvl = level if isinstance(level, bytes) else bytes([level])
    return DiagnosticStatus(level=lvl, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=_fmt(v)) for k, v in values.items()])


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def diag_array(node: Node, statuses: Sequence[DiagnosticStatus]) -> DiagnosticArray:
    msg = DiagnosticArray(status=list(statuses))
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


# --------------------------------------------------------------------------- entry point
@contextmanager
def shutdown_as_external(context: Any) -> Iterator[None]:
    """Around a wait on ``context``: a shutdown (SIGTERM, Ctrl-C) before or during it raises
    ExternalShutdownException.

    rclpy's signal handler shuts the context down; a wait set then fails to build with an
    RCLError ("context is not valid") instead of raising ExternalShutdownException.
    """
    if not rclpy.ok(context=context):
        raise ExternalShutdownException()
    try:
        yield
    except (KeyboardInterrupt, ExternalShutdownException):
        raise
    except Exception:
        if not rclpy.ok(context=context):
            raise ExternalShutdownException() from None
        raise


def spin_once(node: Node, executor: Executor, timeout_sec: float) -> None:
    """``executor.spin_once`` that turns a shutdown mid-wait into ExternalShutdownException
    (:func:`shutdown_as_external`)."""
    with shutdown_as_external(node.context):
        executor.spin_once(timeout_sec=timeout_sec)


def run_node(factory: Callable[[], Node], body: Callable[[Node, Executor], Any] | None = None,
             on_exit: Callable[[Node], int | None] | None = None, args: Sequence[str] | None = None) -> int:
    """Init rclpy, build the node, spin it (or run ``body(node, executor)``), and exit cleanly.

    The one shutdown path of every node (plant, controller, player, recorder). Ctrl-C
    (KeyboardInterrupt) and SIGTERM (rclpy shuts the context down, see :func:`spin_once`)
    both end in ``on_exit(node)`` (the close hook: final report, closing a bag),
    ``destroy_node()``, ``rclpy.try_shutdown()`` and exit code 0. A configuration error at
    start-up is one ``error: ...`` line and exit code 2. The return value is the node's own
    exit code when ``body`` returns one (an int), else 0; a close hook that returns an int
    other than 0 replaces it, one that raises a :class:`DrillTwinError` prints ``error: ...``
    and makes it 2 (any other error in it is a ``warning:`` line).
    """
    use_twin_profile()  # the transport's defaults (ros.transport), before the first participant
    rclpy.init(args=list(args) if args is not None else sys.argv)
    node: Node | None = None
    code = 0
    try:
        node = factory()
        executor = SingleThreadedExecutor(context=node.context)
        executor.add_node(node)
        if body is None:
            while True:
                spin_once(node, executor, 0.5)
        else:
            r = body(node, executor)
            code = int(r) if isinstance(r, int) and not isinstance(r, bool) else 0
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except DrillTwinError as err:
        sys.stderr.write(f"error: {err}\n")
        code = 2
    except Exception:
        # a publish or wait racing the signal handler's shutdown is still a clean stop
        if node is None or rclpy.ok(context=node.context):
            raise
        code = 0
    finally:
        # a second Ctrl-C during the clean-up must not turn into a traceback (restored below: an
        # ignored SIGINT would be inherited by every process this one starts later)
        old_int = (signal.signal(signal.SIGINT, signal.SIG_IGN)
                   if threading.current_thread() is threading.main_thread() else None)
        if node is not None:
            if on_exit is not None:
                try:
                    r = on_exit(node)
                    if isinstance(r, int) and not isinstance(r, bool) and r != 0:
                        code = r
                except DrillTwinError as err:
                    sys.stderr.write(f"error: {err}\n")
                    code = 2
                except Exception as err:  # never lose the clean exit over a report
                    sys.stderr.write(f"warning: close hook failed: {err}\n")
            node.destroy_node()
        rclpy.try_shutdown()
        if old_int is not None:
            signal.signal(signal.SIGINT, old_int)
    return code
