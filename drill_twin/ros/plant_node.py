"""``plant_node``: the drill string on the ROS 2 graph.

Wraps exactly one :class:`drill_twin.runtime.supervisor.Supervisor` (which owns the one
:class:`drill_twin.core.plant.SteppedTwin`) and talks std_msgs/Float64 in SI units on
relative topics (``-r __ns:=/rig1`` namespaces a twin):

- out ``dmm/bit_speed`` [rad/s], ``dmm/tob`` [N m], ``dmm/wob`` [N] every
  ``control_rate_hz / dmm_rate_hz`` control periods (the downhole DMM tool, 50 Hz);
- out ``top_drive/speed`` [rad/s] and ``top_drive/torque`` [N m, applied over the period
  that ended] every control period; ``/clock`` in lock-step; ``/diagnostics`` each second;
- in ``top_drive/torque_cmd`` [N m], held over the next period (zero-order hold); with
  ``top_drive_mode: speed`` instead ``top_drive/speed_ref`` [rad/s], which node 0 reaches at the
  end of the next period (a prescribed motion through the one compiled step, the convention of
  the offline replay ``drill-twin simulate --top-speed-from``); ``top_drive/torque`` is then the
  drive torque that motion takes at the end of the period.

This module translates messages and paces the loop; the decisions are ROS-free state
machines under :mod:`drill_twin.runtime`, each on an injected clock: watchdog, fallback,
command checks, counters, severity and the report are the supervisor's (see its docstring);
the start-up handshake is :mod:`~drill_twin.runtime.handshake`'s; the lock-step reply waits
(the first sample's re-sends), the conflict hold and the end-of-run acknowledgement budget are
:mod:`~drill_twin.runtime.lockstep`'s; the ``/diagnostics`` level is
:mod:`~drill_twin.runtime.diagnostics`'s; the real-time pacer and the monitor batches are
:mod:`~drill_twin.runtime.pacing`'s.

Modes (parameter ``mode``, read-only):

- ``lockstep`` (sim time; the plant drives its own clock from it, other nodes take
  ``use_sim_time:=true``): publish ``/clock``, ``top_drive/torque`` and ``top_drive/speed``
  of step k (then the DMM sample, while the controller computes), wait for exactly one
  ``top_drive/torque_cmd`` reply, then step. Start: once the controller is matched both
  ways, sample 0 goes out and the plant waits for its reply (up to ``startup_timeout_s``;
  sample 0 alone is sent again every 3 s while no reply came, in case its first copy beat the
  match of the controller's reader; the controller's law still runs once per sample). A
  reply that does not come within ``reply_timeout_s`` trips the watchdog: the step takes
  the fallback torque and the plant paces itself at real time until the controller answers
  every sample again (three in a row), then lock-step resumes. Replies received before the
  sample they would answer was published are discarded (``unsolicited_replies``). The reply
  wait is on the command reader and the parameter services alone, the replies taken directly
  (no executor round per step; a full one every 100 steps and for a service request).
- ``realtime``: the loop sleeps to each period's absolute deadline on the steady clock
  (waking only for a command or a parameter request, on a wait set of just those), steps
  with the latest command, then publishes; a sample left unanswered for ``watchdog_timeout_s``
  trips the fallback (the plant's own stalls do not count: the supervisor's ``silence``; before
  each tick the replies already received are taken). The cyclic garbage collector is kept out
  of the periods (what exists at the start is frozen, the loop collects once a second just
  after a tick). A late tick
  steps every period that is due (sim time stays on wall time; up to 5, beyond that sim
  time slips and ``slipped_periods`` counts it); each such tick is a deadline miss.

More than one controller publishing on ``top_drive/torque_cmd`` (two writers answering,
or more than one matched at the start) is an ERROR ("more than one publisher on
top_drive/torque_cmd"): lock-step refuses to step, real time runs on the fallback, until
the graph shows one publisher again (then sample k is re-sent once).

Parameter changes take effect at a step boundary: a change accepted while the plant is at
state k (waiting for its reply, or between ticks) is applied just before state k+1 is
published, so the step k+1 -> k+2 is the first to use it and the DMM sample of state k+1
(when k+1 is a DMM step) shows it; the log says "from step k+1".

The end of a bounded run (``duration_s`` > 0): the last state is published and the plant
waits until every matched reliable reader has acknowledged every sample (up to
``ack_timeout_s``; a reader that did not is named in a warning and in the report's
``unacked_topics``), then exits 0. A fault (blow-up) exits 1. SIGUSR1 (``runtime.graph.PLANT_FINISH_SIGNAL``, what
`drill-twin up` sends on Ctrl-C) ends any run that way at the next step boundary; SIGINT and
SIGTERM stop the node at once (rclpy shuts its context down: nothing can be acknowledged then).
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from array import array
from collections import deque
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration as RosDuration
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time as RosTime
from rcl_interfaces.msg import SetParametersResult
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from .. import topics
from ..config import TwinConfig
from ..core.controllers import check_sampled_stability
from ..errors import ConfigError
from ..params import PARAMS, PARAMS_BY_NAME, change_error
from ..runtime.diagnostics import PlantDiagnostics
from ..runtime.graph import PLANT_FINISH_SIGNAL
from ..runtime.handshake import (DISCOVERY_SETTLE_S, Handshake, discovery_settle_left, other_clock_fault,
                                 parse_awaited)
from ..runtime.lockstep import (FIRST_RESEND_S, AckBudget, ConflictHold, Lockstep, ReplyEvent, ReplyWait,
                                unsolicited)
from ..runtime.warm import kernel_signatures, warm_twin
from ..runtime.pacing import MAX_CATCH_UP, MonitorBatcher, RealtimePacer
from ..runtime.rtsched import QuietGC
from ..runtime.supervisor import (COMMANDS, DEFAULT_MAX_SPEED_REF_RAD_S, DEFAULT_MAX_TORQUE_CMD_NM, FALLBACKS,
                                  Supervisor, SupervisorSettings, command_topic, write_summary)
from .compat import LeanWait, drive_own_ros_time, take_message
from .common import (CLOCK_QOS, CONTROL_QOS, DIAGNOSTICS_QOS, DMM_QOS, MONITOR_QOS, RT_PRIORITY_PARAM, NodeParam,
                     PeriodStats, accept, apply_rt_priority,
                     build_config, declare_node_params, declare_schema_params, diag_array, diag_status, live_values,
                     reject, run_node, shutdown_as_external, spin_once)

__all__ = ["PlantNode", "PLANT_SCHEMA_PARAMS", "PLANT_RUNTIME_PARAMS", "PLANT_NODE_PARAMS",
           "FALLBACKS", "MODES", "FIRST_RESEND_S", "main"]

MODES = ("lockstep", "realtime")
LEAN_ROUND_STEPS = 100  # lock-step: a full executor round every this many steps (the replies need none)

# Every schema entry: the string, bit-rock and stochastic ones are the physics; the
# controller entries (strategy, gains, torque limit, set speed) configure the internal
# fallback speed loop and the drive's torque limit; set_speed_rpm is also the severity reference.
PLANT_SCHEMA_PARAMS: tuple[str, ...] = tuple(p.name for p in PARAMS)
PLANT_RUNTIME_PARAMS: tuple[str, ...] = (
    "wob_kn", "set_speed_rpm", "a0", "a1", "a2", "a3", "stochastic", "nu1", "nu2", "a0m", "torque_limit_nm",
    "strategy", "stiff.kp", "stiff.ki", "softspeed.kp", "softspeed.ki", "ztorque.kp", "ztorque.ki",
    "ztorque.mobility", "ztorque.hp_tau_s",
)

PLANT_NODE_PARAMS: tuple[NodeParam, ...] = (
    NodeParam("mode", "lockstep", "timing: lock-step on sim time (faster than real time) or a wall-clock timer",
              read_only=True, choices=MODES),
    NodeParam("top_drive_mode", "torque", "the command input: torque (top_drive/torque_cmd [N m], held over the "
              "period) or speed (top_drive/speed_ref [rad/s], reached at the end of the period: node 0 moves as "
              "prescribed, top_drive/torque reports the torque that takes)", read_only=True, choices=COMMANDS),
    NodeParam("max_speed_ref_rad_s", DEFAULT_MAX_SPEED_REF_RAD_S, "speed mode: plausibility bound; a speed_ref of "
              "larger magnitude is rejected and counted", "rad/s", 0.001, 1e4, read_only=True),
    NodeParam("reply_timeout_s", 0.5, "lock-step: wall time to wait for one torque_cmd reply before the fallback",
              "s", 0.001, 60.0),
    NodeParam("watchdog_timeout_s", 0.2, "real-time: a sample left unanswered this long (wall time since it went "
              "out, less the plant's own stalls) trips the fallback", "s", 0.001, 60.0),
    NodeParam("fallback", "internal", "torque when the controller is silent: internal speed loop, hold last, or zero",
              choices=FALLBACKS),
    NodeParam("max_torque_cmd_nm", DEFAULT_MAX_TORQUE_CMD_NM, "plausibility bound: a torque_cmd of larger magnitude "
              "is rejected and counted (with or without a torque limit)", "N m", 1.0, 1e12, read_only=True),
    NodeParam("duration_s", 0.0, "sim time to run, then exit 0; 0 = until stopped", "s", 0.0, 1e9, read_only=True),
    NodeParam("startup_timeout_s", 60.0, "wait this long for a controller (and its first reply) before starting on "
              "the fallback; 0 = forever", "s", 0.0, 1e6, read_only=True),
    NodeParam("discovery_settle_s", DISCOVERY_SETTLE_S, "real time: start the clock no earlier than this long after "
              "the controller matched, so that every participant already on the graph has been discovered (a Fast "
              "DDS process that discovers one inside the clock can deliver nothing for 340 ms: docs/ros.md); "
              "0 = at the controller's first reply", "s", 0.0, 60.0, read_only=True),
    NodeParam("ack_timeout_s", 30.0, "end of a bounded run: wait at most this long [wall] for every matched reader "
              "to acknowledge the last samples", "s", 0.0, 3600.0, read_only=True),
    NodeParam("min_dmm_subscribers", 0, "before the first step, wait until dmm/bit_speed has this many matched "
              "subscriptions (a recorder, a test probe) besides matching every subscriber already on the graph",
              "-", 0, 1000, read_only=True),
    NodeParam("await_subscriber", "", "before the first step, also wait until the node of this name (e.g. "
              "recorder; several: comma-separated) subscribes to dmm/bit_speed (NAME:TOPIC: to that output, "
              "e.g. estimator_node:top_drive/speed, or twin/monitor) and every subscriber on the graph is matched; "
              "'' = don't",
              read_only=True),
    RT_PRIORITY_PARAM,
    NodeParam("summary_path", "", "write the run's report (JSON) here on exit, on a fault and on a conflict; "
              "'' = don't", read_only=True),
    NodeParam("severity_window_s", 60.0, "stick-slip severity (Eq. 33) over the last window of the run", "s",
              0.01, 1e6, read_only=True),
    NodeParam("diagnostics_period_s", 1.0, "publish /diagnostics every this much sim time", "s", 0.01, 3600.0,
              read_only=True),
    NodeParam("monitor_period_s", 0.05, "while a viewer subscribes to twin/monitor, publish the steps since the "
              "last batch every this much wall time; 0 = never", "s", 0.0, 10.0, read_only=True),
)

_SPECS = {**PARAMS_BY_NAME, **{p.name: p for p in PLANT_NODE_PARAMS}}  # what a runtime change is checked against


def monitor_message(flat: list[float]) -> Float64MultiArray:
    """A twin/monitor batch: rows x :data:`~drill_twin.topics.MONITOR_COLUMNS`, row-major."""
    ncol = len(topics.MONITOR_COLUMNS)
    rows = len(flat) // ncol
    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label="step", size=rows, stride=rows * ncol),
                    MultiArrayDimension(label=",".join(topics.MONITOR_COLUMNS), size=ncol, stride=ncol)]
    m.data = array("d", flat)
    return m


class _Graph:
    """What the handshake asks of the graph (runtime.handshake.GraphProbe), from the plant's endpoints."""

    def __init__(self, node: "PlantNode") -> None:
        self.node = node

    def speed_matched(self) -> int:
        return self.node.pub_speed.get_subscription_count()

    def cmd_matched(self) -> int:
        return self.node.sub_cmd.get_publisher_count()

    def dmm_matched(self) -> int:
        return self.node.pub_bit.get_subscription_count()

    def writers(self, topic: str) -> list[tuple[str, str]]:
        return [(i.node_namespace, i.node_name) for i in self.node.get_publishers_info_by_topic(topic)]

    def readers(self, topic: str) -> list[tuple[str, str]]:
        return [(i.node_namespace, i.node_name) for i in self.node.get_subscriptions_info_by_topic(topic)]

    def outputs(self) -> list[tuple[str, int, int]]:
        n = self.node
        pubs = (*n._outputs, *((n.pub_monitor,) if n.pub_monitor is not None else ()))
        return [(p.topic_name, p.get_subscription_count(), n.count_subscribers(p.topic_name)) for p in pubs]


class PlantNode(Node):
    """The twin's plant. Build it, then call :meth:`run` (blocks until done or shut down)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("plant_node", **kwargs)
        declare_schema_params(self, PLANT_SCHEMA_PARAMS, PLANT_RUNTIME_PARAMS)
        declare_node_params(self, PLANT_NODE_PARAMS)
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        self.mode: str = g("mode")
        if self.mode not in MODES:
            raise ConfigError(f"plant_node: mode '{self.mode}': choose one of {', '.join(MODES)}")
        if self.mode == "lockstep" and not g("use_sim_time"):
            # The plant IS the clock: it drives its own ROS clock from the sim time it publishes
            # (rather than subscribing to its own /clock, which costs a third of the step).
            drive_own_ros_time(self)
            self._own_clock = True
        else:
            self._own_clock = False
        cfg: TwinConfig = build_config(live_values(self, PLANT_SCHEMA_PARAMS))
        try:
            settings = SupervisorSettings(fallback=g("fallback"), max_torque_cmd_nm=g("max_torque_cmd_nm"),
                                          severity_window_s=g("severity_window_s"), command=g("top_drive_mode"),
                                          max_speed_ref_rad_s=g("max_speed_ref_rad_s"))
        except ConfigError as err:
            raise ConfigError(f"plant_node: {err}") from err
        self.sup = Supervisor(cfg, cfg.controller.control_period_s, settings, log=self._log)
        self.twin = self.sup.twin
        self.period_s = self.sup.period_s
        ratio = (1.0 / cfg.dmm_rate_hz) / self.period_s
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError(f"plant_node: dmm_rate_hz = {cfg.dmm_rate_hz} Hz must divide the control rate "
                              f"{1.0 / self.period_s:g} Hz (one DMM sample every whole number of control periods)")
        self.dmm_every = int(round(ratio))
        self.duration_steps = int(round(g("duration_s") / self.period_s)) if g("duration_s") > 0 else None
        self._finish_requested = False  # request_finish (PLANT_FINISH_SIGNAL)
        self._diag = PlantDiagnostics(self.period_s, g("diagnostics_period_s"), realtime=self.mode == "realtime")

        self.pub_clock = self.create_publisher(ClockMsg, topics.CLOCK, CLOCK_QOS) if self.mode == "lockstep" else None
        self.pub_speed = self.create_publisher(Float64, topics.TOP_SPEED, CONTROL_QOS)
        self.pub_torque = self.create_publisher(Float64, topics.TOP_TORQUE, CONTROL_QOS)
        self.pub_bit = self.create_publisher(Float64, topics.BIT_SPEED, DMM_QOS)
        self.pub_tob = self.create_publisher(Float64, topics.TOB, DMM_QOS)
        self.pub_wob = self.create_publisher(Float64, topics.WOB, DMM_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.monitor_period_s = float(g("monitor_period_s"))
        self.pub_monitor = (self.create_publisher(Float64MultiArray, topics.MONITOR, MONITOR_QOS)
                            if self.monitor_period_s > 0 else None)
        self._mon = MonitorBatcher(self.monitor_period_s)  # rows of MONITOR_COLUMNS since the last batch
        self.top_drive_mode: str = g("top_drive_mode")
        self.sub_cmd = self.create_subscription(Float64, command_topic(self.top_drive_mode), self._on_cmd,
                                                CONTROL_QOS)
        self._outputs = (self.pub_speed, self.pub_torque, self.pub_bit, self.pub_tob, self.pub_wob,
                         *((self.pub_clock,) if self.pub_clock is not None else ()))
        try:  # (the monitor too: a viewer)
            self._awaited = parse_awaited(g("await_subscriber"),
                                          [p.topic_name for p in (*self._outputs, *((self.pub_monitor,)
                                                                   if self.pub_monitor is not None else ()))],
                                          self.resolve_topic_name, self.pub_bit.topic_name)
        except ConfigError as err:
            raise ConfigError(f"plant_node: {err}") from err

        self._t_pub_ns = 0
        self._t_pub_wall = 0.0
        self._lockstep = Lockstep(time.monotonic, g("startup_timeout_s"), self.sup.command_topic.rsplit("/", 1)[-1],
                                  FIRST_RESEND_S, log=self._log)
        self._conflict_reported = False
        self._lean: LeanWait | None = None  # lock-step: the wait on the command reader and the services
        self._rtt: deque[float] = deque(maxlen=5000)
        self.dmm_stats = PeriodStats(1.0 / cfg.dmm_rate_hz)
        self.tick_stats = PeriodStats(self.period_s)
        self._wall0 = time.monotonic()
        self._wall_end: float | None = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._hold_timer = None
        self._pacer = RealtimePacer(self.period_s, MAX_CATCH_UP)
        self.unacked_topics: list[str] = []
        self.controller_matched: bool | None = None  # None: the handshake has not ended yet
        self._matched_at: float | None = None  # when the handshake matched the controller [monotonic]

        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self.get_logger().info(
            f"plant: {self.mode}, control {1.0 / self.period_s:g} Hz, DMM {cfg.dmm_rate_hz:g} Hz, "
            f"WOB {cfg.wob_kn:g} kN, {'stochastic' if cfg.stochastic else 'deterministic'}, "
            f"seed {cfg.seed}, fallback {settings.fallback}, command delay {self.sup.delay} periods, "
            f"top drive {self.top_drive_mode} ({self.sub_cmd.topic_name})")
        # the latency rule's stability, for the plant's own loop (the internal fallback and hand-over)
        self.stability_warning = check_sampled_stability(cfg.controller, cfg.string.ir_kg_m2)
        if self.stability_warning:
            self.get_logger().warning(f"internal speed loop: {self.stability_warning}")
        self._signatures: int | None = None
        self.warm_s: float | None = None  # seconds the kernels took to compile or load (run(), before the handshake)
        self.rt_priority = 0  # the SCHED_FIFO priority run() applied (rt_priority, real time only)

    # ------------------------------------------------------------------ plumbing
    @property
    def cfg(self) -> TwinConfig:
        return self.sup.cfg

    @property
    def fault(self) -> str | None:
        return self.sup.fault

    @property
    def finished(self) -> bool:
        return self.sup.finished

    @property
    def first_resends(self) -> int:
        """Lock-step: copies of sample 0 sent again for want of a reply."""
        return self._lockstep.first_resends

    def _log(self, level: str, text: str) -> None:
        log = self.get_logger()
        if level == "error":
            log.error(text)
        elif level == "warning":
            log.warning(text, throttle_duration_sec=5.0) if text.startswith("rejected") else log.warning(text)
        else:
            log.info(text)

    # ------------------------------------------------------------------ parameters
    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        why = change_error(((p.name, p.value) for p in params), _SPECS)
        if why is None and any(p.name in PLANT_SCHEMA_PARAMS for p in params):
            try:
                build_config(live_values(self, PLANT_SCHEMA_PARAMS, params))
            except ConfigError as err:
                why = str(err)
        return accept() if why is None else reject(why)

    def _apply(self, params: list[Parameter]) -> None:
        names = {p.name for p in params}
        if "fallback" in names:
            self.sup.set_fallback(self.get_parameter("fallback").value)
        if names & set(PLANT_SCHEMA_PARAMS):  # physics: at the next step boundary (see the module docstring)
            self.sup.queue_params(build_config(live_values(self, PLANT_SCHEMA_PARAMS)),
                                  names & set(PLANT_SCHEMA_PARAMS))

    # ------------------------------------------------------------------ commands
    def _on_cmd(self, msg: Float64, info: Any) -> None:
        rx = int(info.get("received_timestamp", 0)) if isinstance(info, dict) else 0
        if self.mode == "lockstep" and unsolicited(rx, self._t_pub_ns):
            self.sup.unsolicited_replies += 1  # answers no sample we are waiting on
            return
        gid = info.get("publisher_gid") if isinstance(info, dict) else None
        writer = bytes(gid["data"]) if isinstance(gid, dict) and gid.get("data") else None
        self.sup.offer(msg.data, writer, time.monotonic())
        if self.sup.conflict is not None and not self._conflict_reported:
            self._report_conflict()

    def _report_conflict(self) -> None:
        self._conflict_reported = True
        self._publish_diagnostics()
        self._write_summary()

    def _cmd_publishers(self) -> int:
        """Publishers matched on our torque_cmd reader."""
        return self.sub_cmd.get_publisher_count()

    def _clear_conflict(self) -> None:
        if self.sup.clear_conflict():
            self._conflict_reported = False
            self._publish_diagnostics()
            self._write_summary()

    # ------------------------------------------------------------------ outputs
    def _publish_outputs(self, final: bool = False) -> None:
        tw = self.twin
        k = tw.steps
        wall = time.time()  # the monitor's row time: just before this step's samples are published
        if self.pub_clock is not None:
            ns = int(round(tw.t * 1e9))
            c = ClockMsg()
            c.clock.sec, c.clock.nanosec = divmod(ns, 1_000_000_000)
            if self._own_clock:
                self.get_clock().set_ros_time_override(RosTime(nanoseconds=ns))
            self.pub_clock.publish(c)
        self.pub_torque.publish(Float64(data=tw.torque_nm))
        # Lock-step: the controller's input first, the DMM sample overlaps its reply. Real time: the DMM
        # sample first, as the controller process woken by its input may take this core at once (the
        # scheduler puts a wakee beside its waker) and delay the DMM sample by its whole reply; the
        # three publishes first delay the input by about 0.1 ms of its 10 ms period (bench_ros, one CPU
        # hog, 4 runs each side by side: DMM p99 at a subscriber 1.93 -> 1.62 ms, median)
        realtime = self.mode == "realtime"
        if not final and not realtime:
            self._send_sample()
        if k % self.dmm_every == 0:
            self.pub_bit.publish(Float64(data=tw.bit_speed))
            self.pub_tob.publish(Float64(data=tw.tob))
            self.pub_wob.publish(Float64(data=tw.wob_n))
            if realtime:  # wall-clock period statistics mean nothing in lock-step
                self.dmm_stats.mark(time.monotonic())
        if not final and realtime:
            self._send_sample()
        if self._diag.due(k):
            self._publish_diagnostics()
        if self.pub_monitor is not None:
            self._monitor(wall, k % self.dmm_every == 0, final)

    def _monitor(self, wall: float, dmm: bool, final: bool) -> None:
        """Buffer this step for twin/monitor; publish the batch every monitor_period_s [wall] or at the end."""
        now = time.monotonic()
        tw, nan = self.twin, math.nan
        self._mon.add(now, (tw.t, wall, tw.top_speed, tw.torque_nm,
                            tw.bit_speed if dmm else nan, tw.tob if dmm else nan, tw.wob_n if dmm else nan))
        if not self._mon.due(now, final):
            return
        assert self.pub_monitor is not None
        batch = self._mon.take(now, self.pub_monitor.get_subscription_count() > 0)
        if batch is not None:
            self.pub_monitor.publish(monitor_message(batch))

    def _send_sample(self) -> None:
        """Publish top_drive/speed of the current state (a new sample: earlier replies no longer count)."""
        self._t_pub_ns = time.time_ns()
        self._t_pub_wall = time.monotonic()
        self.sup.begin_sample(self._t_pub_wall)
        self.pub_speed.publish(Float64(data=self.twin.top_speed))

    def _on_fault(self) -> None:
        self._publish_diagnostics()
        self._write_summary()
        self._hold_timer = self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)

    def report(self) -> dict[str, Any]:
        wall = (self._wall_end or time.monotonic()) - self._wall0
        p50, p99, jmax = self.dmm_stats.jitter_ms()
        rtt = np.asarray(self._rtt) * 1e3 if self._rtt else np.zeros(1)
        t = self.twin.t
        return self.sup.report({
            "mode": self.mode,
            "wall_s": wall,
            "realtime_factor": t / wall if wall > 0 else 0.0,
            "torque_cmd_publishers": self._cmd_publishers(),
            "dmm_jitter_p50_ms": p50,
            "dmm_jitter_p99_ms": p99,
            "dmm_jitter_max_ms": jmax,
            "dmm_missed_periods": self.dmm_stats.missed,
            "reply_rtt_p50_ms": float(np.percentile(rtt, 50)),
            "reply_rtt_p99_ms": float(np.percentile(rtt, 99)),
            "unacked_topics": list(self.unacked_topics),
            "kernels_ready_s": self.warm_s,
            # kernels compiled or loaded after the warm-up (inside the run): 0 when warming covered them
            "kernels_after_start": kernel_signatures() - self._signatures if self._signatures is not None else None,
            "controller_matched": self.controller_matched,
            "stability_warning": self.stability_warning or "",
            "rt_priority": self.rt_priority,  # SCHED_FIFO priority applied (0: the normal policy)
            "dds_profile": os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE", ""),  # ros.transport (or the user's)
        })

    def _publish_diagnostics(self) -> None:
        r = self.report()
        level, message = self._diag.level(r)  # the policy: runtime.diagnostics
        self.pub_diag.publish(diag_array(self, [diag_status(f"{self.get_name()}: plant", level, message, r,
                                                            hardware_id=f"drill_twin{self.get_namespace().rstrip('/')}")]))

    def _write_summary(self) -> None:
        path = self.get_parameter("summary_path").value
        if path:
            write_summary(path, self.report())

    def on_exit(self) -> None:
        text = (f"plant done: t = {self.twin.t:.3f} s, severity {self.sup.severity():.3f}, "
                f"watchdog trips {self.sup.watchdog_trips}, rejected {self.sup.rejected_commands}")
        if rclpy.ok(context=self.context):
            self.get_logger().info(text)
        else:  # after a signal the context is gone, and with it /rosout
            sys.stderr.write(f"[{self.get_name()}] {text}\n")
        self._write_summary()

    # ------------------------------------------------------------------ running
    def _spin_until(self, ex: Executor, done, deadline: float | None, step_s: float = 0.05) -> bool:
        """Spin until ``done()`` or the wall ``deadline``; True when done."""
        while not done():
            rem = None if deadline is None else deadline - time.monotonic()
            if rem is not None and rem <= 0:
                return False
            spin_once(self, ex, step_s if rem is None else min(rem, step_s))
        return True

    def handshake(self, ex: Executor) -> bool:
        """Wait for a controller (matched both ways), then briefly for every subscriber on the graph.

        True when a controller is there; after ``startup_timeout_s`` without one, False (the
        run starts on the fallback). The decisions are :class:`~drill_twin.runtime.handshake.Handshake`'s;
        this spins the executor between its looks at the graph.
        """
        hs = Handshake(time.monotonic, self.get_parameter("startup_timeout_s").value, self.pub_speed.topic_name,
                       self.sub_cmd.topic_name, min_dmm_subscribers=self.get_parameter("min_dmm_subscribers").value,
                       awaited=self._awaited, log=self._log)
        graph = _Graph(self)
        while (wait := hs.poll(graph)) is not None:
            spin_once(self, ex, wait)
        if hs.conflict is not None:
            self.sup.set_conflict(hs.conflict)
        self._matched_at = hs.matched_at
        self._wall0 = time.monotonic()
        return bool(hs.matched)

    def warm(self) -> float:
        """Compile or load every kernel the plant needs (on a throwaway twin); logged, in the report."""
        self.warm_s = warm_twin(self.cfg, self.period_s)
        self._signatures = kernel_signatures()
        self.get_logger().info(f"kernels ready in {self.warm_s:.2f} s (compiled or loaded before the handshake)")
        return self.warm_s

    def run(self, ex: Executor) -> int:
        if threading.current_thread() is threading.main_thread():
            signal.signal(PLANT_FINISH_SIGNAL, lambda signum, frame: self.request_finish())
        self.warm()  # never inside the first period: with a cold cache that is about a minute
        self.rt_priority = apply_rt_priority(self, self.mode == "realtime")  # its threads, before the clock
        matched = self.handshake(ex)
        self.controller_matched = matched
        other = self._other_clock()
        if other:  # another sim-time twin in this domain: its /clock and ours would interleave
            self.sup.set_fault(other)
            self._on_fault()
            return self._hold(ex)
        if self.mode == "lockstep":
            return self._run_lockstep(ex, matched)
        return self._run_realtime(ex, matched)

    def _other_clock(self) -> str | None:
        """Lock-step: another publisher of our /clock (a second lock-step twin, a player with --clock)."""
        if self.pub_clock is None:
            return None
        return other_clock_fault(self.pub_clock.topic_name, self.count_publishers(self.pub_clock.topic_name))

    def _done(self) -> bool:
        return self.duration_steps is not None and self.twin.steps >= self.duration_steps

    def request_finish(self) -> None:
        """End the run at the next step boundary as a bounded run ends (``PLANT_FINISH_SIGNAL``: `up` on
        Ctrl-C): the last state out, every matched reader's acknowledgement awaited, exit 0. A
        SIGINT or SIGTERM shuts the context down at once, and nothing can be acknowledged then."""
        self._finish_requested = True

    # -- lock-step
    def _hold_conflict(self, ex: Executor) -> None:
        """Lock-step with more than one torque_cmd publisher: don't step, report, until one is left; re-send."""
        if not self._conflict_reported:
            self._report_conflict()
        hold = ConflictHold(time.monotonic, self.sup.conflict_text)
        while hold.holding(self._cmd_publishers()):
            spin_once(self, ex, hold.SPIN_S)
            diag, log = hold.after_spin()
            if diag:
                self._publish_diagnostics()
            if log:
                self.get_logger().error(hold.line(self._cmd_publishers()))
        self._clear_conflict()
        self._send_sample()  # the current sample again, for the one controller left

    def _await(self, ex: Executor, wait: ReplyWait, conflicts: bool = True) -> bool:
        """Spin until ``wait`` (runtime.lockstep) is over; True when the reply came. It may ask for the
        sample again (the first one) and, with ``conflicts``, for a conflict to be held out first.

        A plant that drives its own clock (lock-step, the default) reads nothing but its command
        input: it waits on that reader and its services alone and takes the replies itself
        (:meth:`_wait_lean`), without an executor round per reply; anything else (the /clock reader
        of ``use_sim_time``) gets the executor."""
        sup = self.sup
        lean = self._own_clock
        while True:
            ev = wait.poll(bool(sup.replies), conflicts and sup.conflict is not None)
            if ev is ReplyEvent.SPIN:
                if lean:
                    self._wait_lean(ex, wait.wait_s)
                else:
                    spin_once(self, ex, wait.wait_s)
            elif ev is ReplyEvent.RESEND:
                self._send_sample()
            elif ev is ReplyEvent.CONFLICT:
                self._hold_conflict(ex)
                wait.conflict_held()
            else:
                return ev is ReplyEvent.GOT

    def _wait_lean(self, ex: Executor, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` on the command reader and the services (compat.LeanWait); take every
        command there (with its info: the writer, the reception time); a service request gets an
        executor round. The lock-step reply wait and the real-time loop's sleep to its deadline."""
        with shutdown_as_external(self.context):
            if self._lean is None:
                self._lean = LeanWait(self.context, (self.sub_cmd,), tuple(self.services))
            ready, service = self._lean.wait(timeout_s)
        if ready:
            self._take_commands()
        if service:
            spin_once(self, ex, 0.0)

    def _take_commands(self) -> None:
        """Take every command the reader holds now (with its info), without waiting."""
        sub = self.sub_cmd
        with sub.handle:
            while (got := take_message(sub, False)) is not None:
                self._on_cmd(*got)

    def _run_lockstep(self, ex: Executor, matched: bool) -> int:
        sup, ls = self.sup, self._lockstep
        if not matched:
            sup.fallback_active = True
        while not (self._done() or self._finish_requested):
            sup.apply_pending()
            self._publish_outputs()
            if self._own_clock and self.twin.steps % LEAN_ROUND_STEPS == 0:
                spin_once(self, ex, 0.0)  # the replies are taken without the executor: QoS and graph events here
            if not sup.fallback_active:  # (the first sample: the first-reply handshake, see runtime.lockstep)
                got = self._await(ex, ls.await_reply(self.get_parameter("reply_timeout_s").value))
                if got:
                    self._rtt.append(time.monotonic() - self._t_pub_wall)
                torque = sup.lockstep_command(got, ls.why)
                if not got:
                    self._publish_diagnostics()
            else:  # real-time pace: one control period per sample, newest reply wins
                self._spin_until(ex, lambda: sup.conflict is not None, self._t_pub_wall + self.period_s, self.period_s)
                while sup.conflict is not None:
                    self._hold_conflict(ex)
                    self._spin_until(ex, lambda: sup.conflict is not None, self._t_pub_wall + self.period_s,
                                     self.period_s)
                was = sup.fallback_active
                torque = sup.paced_command()
                if was and not sup.fallback_active:
                    self._publish_diagnostics()
            ls.stepped()
            if not sup.step(torque):
                self._on_fault()
                return self._hold(ex)
        return self._finish(ex)

    def _finish(self, ex: Executor) -> int:
        """End of a bounded run (or a finish request): the last state out, then wait for every reader's
        acknowledgement."""
        if self._done():  # (a run ended on request is not complete)
            self.sup.finish()
        self._publish_outputs(final=True)
        self._wall_end = time.monotonic()
        self._publish_diagnostics()
        self._await_acks(self.get_parameter("ack_timeout_s").value)
        if self.fault is not None:
            self._write_summary()
        return self.sup.exit_code

    def _await_acks(self, budget_s: float) -> None:
        """Wait (up to ``budget_s`` in all) until every matched reliable reader has acknowledged every sample.

        Publication is asynchronous: a process that exits right after its last publish can
        take samples with it (a dropped one is repaired only while the writer lives).
        """
        acks = AckBudget(time.monotonic, budget_s)
        # (the monitor too: a viewer's last batch would otherwise go with this process's shared memory)
        for p in (*self._outputs, self.pub_diag, *((self.pub_monitor,) if self.pub_monitor is not None else ())):
            rem = acks.remaining()
            if p.get_subscription_count() and not p.wait_for_all_acked(RosDuration(nanoseconds=int(rem * 1e9))):
                acks.missed(p.topic_name)
        self.unacked_topics.extend(acks.unacked)
        warning = acks.warning()
        if warning:
            self.get_logger().warning(warning)

    # -- real time
    def _run_realtime(self, ex: Executor, matched: bool) -> int:
        self._publish_outputs()
        if matched:
            t = self.get_parameter("startup_timeout_s").value
            if not self._await(ex, ReplyWait(time.monotonic, None if t == 0 else t), conflicts=False):
                self.get_logger().warning(f"no reply to the first top_drive/speed sample within {t:g} s: starting anyway")
        self._settle(ex)
        # (the full collection and freeze first: tens of ms, which inside the clock slipped the first periods)
        with QuietGC() as quiet:
            # the clock starts when the controller has answered once, as a drive is enabled
            self.sup.watch_from(time.monotonic())
            self._pacer.start(time.monotonic(), 0)  # wall time of state 0 of this time base
            self._wall0 = self._pacer.t0
            # the DMM's period statistics start with the clock: state 0's sample went out before the
            # wait for the first reply, and an interval across that wait is no period of the run
            self.dmm_stats.reset_origin()
            self._pace(ex, quiet)
        if self.fault is not None and not self.finished:
            return self._hold(ex)
        self._wall_end = time.monotonic()
        self._await_acks(self.get_parameter("ack_timeout_s").value)
        return self.sup.exit_code

    def _settle(self, ex: Executor) -> None:
        """Real time: keep the clock stopped until ``discovery_settle_s`` after the controller matched
        (runtime.handshake.DISCOVERY_SETTLE_S), spinning; a finish request ends the wait."""
        left = discovery_settle_left(time.monotonic(), self._matched_at, self.get_parameter("discovery_settle_s").value)
        if left > 0:
            self.get_logger().info(f"clock starts in {left:.2f} s (discovery_settle_s: the graph's participants "
                                   "discovered first)")
            self._spin_until(ex, lambda: self._finish_requested, time.monotonic() + left, 0.05)

    def _pace(self, ex: Executor, quiet: QuietGC) -> None:
        """The real-time loop: sleep to the next state's absolute deadline (runtime.pacing), waking only
        for a command (taken and handled here) or a service request (left to the executor), then tick.
        After each tick, with the DMM sample out: once a second a full executor round (QoS events,
        anything else the node holds) and the loop's cyclic-garbage collection (runtime.rtsched)."""
        pacer, tw = self._pacer, self.twin
        per_second = max(1, int(round(1.0 / self.period_s)))
        ticks = 0
        while not (self.finished or self.fault is not None or self._finish_requested):
            rem = pacer.next_due(tw.steps) - time.monotonic()
            if rem > 0:
                self._wait_lean(ex, rem)
                continue
            # due (or late: the plant itself stalled): first take the replies already here, so an
            # answer that came before this tick applies and counts as the controller's sign of life
            self._take_commands()
            self._tick()
            ticks += 1
            if ticks % per_second == 0:
                spin_once(self, ex, 0.0)
                quiet.collect()

    def _tick(self) -> None:
        """Step as many periods as wall time says are due (catching up at most ``MAX_CATCH_UP``: runtime.pacing)."""
        sup = self.sup
        if self.finished or self.fault is not None:
            return
        now = time.monotonic()
        self.tick_stats.mark(now)
        if sup.conflict is not None and not ConflictHold.holding(self._cmd_publishers()):
            self._clear_conflict()
        due = self._pacer.tick(now, self.twin.steps)  # too far behind: sim time slips rather than races
        if due.steps < 1:
            return
        sup.deadline_misses += due.missed
        sup.slipped_periods += due.slipped
        if due.slipped:  # the plant's own stall: no silence of the controller's (runtime.supervisor)
            sup.excuse(due.slipped * self.period_s)
        timeout = self.get_parameter("watchdog_timeout_s").value
        for i in range(due.steps):
            was = sup.fallback_active, sup.degraded
            torque = sup.realtime_command(sup.silence(now), timeout, first=i == 0)
            if (sup.fallback_active, sup.degraded) != was:
                self._publish_diagnostics()
            if not sup.step(torque):
                self._on_fault()
                return
            if self._done():
                sup.finish()
                self._publish_outputs(final=True)
                if self.fault is not None:
                    self._write_summary()
                return
            sup.apply_pending()
            self._publish_outputs()

    def _hold(self, ex: Executor) -> int:
        """After a fault: exit (status 1) at once for a bounded run, else hold (diagnostics only) until stopped."""
        if self.duration_steps is None:
            self._spin_until(ex, lambda: self._finish_requested, None, 0.5)
        return self.sup.exit_code


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, body=lambda node, ex: node.run(ex), on_exit=lambda node: node.on_exit(), args=args)


if __name__ == "__main__":
    sys.exit(main())
