"""``plant_node``: the drill string on the ROS 2 graph.

Wraps exactly one :class:`drill_twin.core.plant.TwinPlant` (the one physics) and talks
std_msgs/Float64 in SI units on relative topics (``-r __ns:=/rig1`` namespaces a twin):

- out ``dmm/bit_speed`` [rad/s], ``dmm/tob`` [N m], ``dmm/wob`` [N] every
  ``control_rate_hz / dmm_rate_hz`` control periods (the downhole DMM tool, 50 Hz);
- out ``top_drive/speed`` [rad/s] and ``top_drive/torque`` [N m, applied over the period
  that ended] every control period; ``/clock`` in lock-step; ``/diagnostics`` each second;
- in ``top_drive/torque_cmd`` [N m], held over the next period (zero-order hold).

Modes (parameter ``mode``, read-only):

- ``lockstep`` (sim time; the plant drives its own clock from it, other nodes take
  ``use_sim_time:=true``): publish ``/clock``, ``top_drive/torque`` and ``top_drive/speed`` of step k
  (then the DMM sample, while the controller computes), wait for exactly one
  ``top_drive/torque_cmd`` reply, then step. A reply that does not come within ``reply_timeout_s`` trips the watchdog: the
  step takes the ``fallback`` torque and the plant paces itself at real time until the
  controller answers every sample again (three in a row), then lock-step resumes.
  Replies received before the sample they would answer was published are discarded.
- ``realtime``: a steady-clock timer at the control rate steps with the latest command,
  then publishes; no command for ``watchdog_timeout_s`` trips the fallback. A late tick
  steps every period that is due (sim time stays on wall time; up to 5, beyond that sim
  time slips and ``slipped_periods`` counts it); each such tick is a deadline miss.

Fallbacks: ``hold`` (last applied torque), ``zero`` (drive torque off), ``internal``
(the drive's own speed loop: the plant's ``strategy`` and gains at ``set_speed_rpm``,
taking over bumplessly from the last applied torque).

A non-finite or non-numeric command is rejected and counted, never integrated (the last
good command is held). A blown-up state is a fault: the plant stops publishing data,
reports ERROR on ``/diagnostics`` and holds (with ``duration_s`` > 0 it exits 1).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration as RosDuration
from rclpy.time import Time as RosTime
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.msg import SetParametersResult
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64

from ..config import ControllerConfig, TwinConfig
from ..core.controllers import PIController
from ..core.plant import TwinPlant, make_plant
from ..errors import BlowUpError, ConfigError
from ..params import PARAMS
from .. import topics
from .common import (CLOCK_QOS, CONTROL_QOS, DIAGNOSTICS_QOS, DMM_QOS, ERROR, OK, WARN, NodeParam, PeriodStats,
                     accept, build_config, declare_node_params, declare_schema_params, diag_array, diag_status,
                     finite_float, live_values, reject, run_node, spin_once)

__all__ = ["PlantNode", "PLANT_SCHEMA_PARAMS", "PLANT_RUNTIME_PARAMS", "PLANT_NODE_PARAMS", "FALLBACKS", "MODES", "main"]

MODES = ("lockstep", "realtime")
FALLBACKS = ("internal", "hold", "zero")

# Every schema entry: the string, bit-rock and stochastic ones are the physics; the
# controller entries (strategy, gains, torque limit, set speed) configure the internal
# fallback speed loop and the drive's torque limit; set_speed_rpm is also the severity reference.
PLANT_SCHEMA_PARAMS: tuple[str, ...] = tuple(p.name for p in PARAMS)
PLANT_RUNTIME_PARAMS: tuple[str, ...] = (
    "wob_kn", "set_speed_rpm", "a0", "a1", "a2", "a3", "stochastic", "nu1", "nu2", "a0m", "torque_limit_nm",
    "strategy", "stiff.kp", "stiff.ki", "softspeed.kp", "softspeed.ki", "ztorque.kp", "ztorque.ki",
    "ztorque.mobility", "ztorque.hp_tau_s",
)
_REBUILD = {"a0", "a1", "a2", "a3", "stochastic", "nu1", "nu2", "a0m"}

PLANT_NODE_PARAMS: tuple[NodeParam, ...] = (
    NodeParam("mode", "lockstep", "timing: lock-step on sim time (faster than real time) or a wall-clock timer",
              read_only=True, choices=MODES),
    NodeParam("reply_timeout_s", 0.5, "lock-step: wall time to wait for one torque_cmd reply before the fallback",
              "s", 0.001, 60.0),
    NodeParam("watchdog_timeout_s", 0.2, "real-time: no torque_cmd for this long trips the fallback", "s", 0.001, 60.0),
    NodeParam("fallback", "internal", "torque when the controller is silent: internal speed loop, hold last, or zero",
              choices=FALLBACKS),
    NodeParam("duration_s", 0.0, "sim time to run, then exit 0; 0 = until stopped", "s", 0.0, 1e9, read_only=True),
    NodeParam("startup_timeout_s", 60.0, "wait this long for a controller before starting on the fallback; 0 = forever",
              "s", 0.0, 1e6, read_only=True),
    NodeParam("min_dmm_subscribers", 0, "before the first step, wait until dmm/bit_speed has this many matched "
              "subscriptions (a recorder, a test probe) besides matching every subscriber already on the graph",
              "-", 0, 1000, read_only=True),
    NodeParam("await_subscriber", "", "before the first step, also wait until the node of this name (e.g. "
              "recorder) subscribes to dmm/bit_speed and every subscriber on the graph is matched; '' = don't",
              read_only=True),
    NodeParam("summary_path", "", "write the run's final report (JSON) here on exit; '' = don't", read_only=True),
    NodeParam("severity_window_s", 60.0, "stick-slip severity (Eq. 33) over the last window of the run", "s",
              0.01, 1e6, read_only=True),
    NodeParam("diagnostics_period_s", 1.0, "publish /diagnostics every this much sim time", "s", 0.01, 3600.0,
              read_only=True),
)

_SYNC_TO_RESUME = 3  # replies in a row, one per sample, before lock-step resumes
_MAX_CATCH_UP = 5  # real time: periods stepped in one late tick before sim time is let slip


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
        if g("fallback") not in FALLBACKS:
            raise ConfigError(f"plant_node: fallback '{g('fallback')}': choose one of {', '.join(FALLBACKS)}")
        if self.mode == "lockstep" and not g("use_sim_time"):
            # The plant IS the clock: it drives its own ROS clock from the sim time it publishes
            # (rather than subscribing to its own /clock, which costs a third of the step).
            self.get_clock()._set_ros_time_is_active(True)
            self._own_clock = True
        else:
            self._own_clock = False
        self.cfg: TwinConfig = build_config(live_values(self, PLANT_SCHEMA_PARAMS))
        self.twin = TwinPlant(self.cfg, self.cfg.controller.control_period_s)
        self.period_s = self.twin.period_s
        ratio = (1.0 / self.cfg.dmm_rate_hz) / self.period_s
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError(f"plant_node: dmm_rate_hz = {self.cfg.dmm_rate_hz} Hz must divide the control rate "
                              f"{1.0 / self.period_s:g} Hz (one DMM sample every whole number of control periods)")
        self.dmm_every = int(round(ratio))
        self.duration_steps = int(round(g("duration_s") / self.period_s)) if g("duration_s") > 0 else None
        self.diag_every = max(1, int(round(g("diagnostics_period_s") / self.period_s)))
        self._sev = deque(maxlen=max(2, int(round(g("severity_window_s") / self.period_s)) + 1))

        self.pub_clock = self.create_publisher(ClockMsg, topics.CLOCK, CLOCK_QOS) if self.mode == "lockstep" else None
        self.pub_speed = self.create_publisher(Float64, topics.TOP_SPEED, CONTROL_QOS)
        self.pub_torque = self.create_publisher(Float64, topics.TOP_TORQUE, CONTROL_QOS)
        self.pub_bit = self.create_publisher(Float64, topics.BIT_SPEED, DMM_QOS)
        self.pub_tob = self.create_publisher(Float64, topics.TOB, DMM_QOS)
        self.pub_wob = self.create_publisher(Float64, topics.WOB, DMM_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.sub_cmd = self.create_subscription(Float64, topics.TORQUE_CMD, self._on_cmd, CONTROL_QOS)
        self._outputs = (self.pub_speed, self.pub_torque, self.pub_bit, self.pub_tob, self.pub_wob,
                         *((self.pub_clock,) if self.pub_clock is not None else ()))

        # health counters
        self.watchdog_trips = 0
        self.rejected_commands = 0
        self.unsolicited_replies = 0
        self.clamped_commands = 0
        self.late_commands = 0
        self.deadline_misses = 0
        self.slipped_periods = 0
        self.fallback_active = False
        self.fault: str | None = None
        self.finished = False
        self._sync = 0
        self._replies: list[float | None] = []
        self._t_pub_ns = 0
        self._last_good_cmd = 0.0
        self._last_cmd_wall = 0.0
        self._internal: PIController | None = None
        self._internal_live = False
        self._rtt: deque[float] = deque(maxlen=5000)
        self._t_pub_wall = 0.0
        self.dmm_stats = PeriodStats(1.0 / self.cfg.dmm_rate_hz)
        self.tick_stats = PeriodStats(self.period_s)
        self._wall0 = time.monotonic()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = None
        self._hold_timer = None
        self._wall_end: float | None = None

        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self.get_logger().info(
            f"plant: {self.mode}, control {1.0 / self.period_s:g} Hz, DMM {self.cfg.dmm_rate_hz:g} Hz, "
            f"WOB {self.cfg.wob_kn:g} kN, {'stochastic' if self.cfg.stochastic else 'deterministic'}, "
            f"seed {self.cfg.seed}, fallback {g('fallback')}")

    # ------------------------------------------------------------------ parameters
    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if isinstance(p.value, float) and not math.isfinite(p.value):
                return reject(f"{p.name} must be finite, got {p.value}")
            if p.name == "fallback" and p.value not in FALLBACKS:
                return reject(f"fallback '{p.value}': choose one of {', '.join(FALLBACKS)}")
        if any(p.name in PLANT_SCHEMA_PARAMS for p in params):
            try:
                build_config(live_values(self, PLANT_SCHEMA_PARAMS, params))
            except ConfigError as err:
                return reject(str(err))
        return accept()

    def _apply(self, params: list[Parameter]) -> None:
        names = {p.name for p in params}
        if not names & set(PLANT_SCHEMA_PARAMS):
            return
        cfg = build_config(live_values(self, PLANT_SCHEMA_PARAMS))
        if "wob_kn" in names:
            self.twin.wob_n = cfg.wob_n
            self.get_logger().info(f"WOB -> {cfg.wob_kn:g} kN at t = {self.twin.t:.3f} s (step {self.twin.steps})")
        if names & _REBUILD:
            self.twin.plant = make_plant(cfg)  # same state, new bit-rock law
        self.twin.cfg = cfg
        self.cfg = cfg
        self._internal = None  # rebuilt (bumplessly) when next needed

    # ------------------------------------------------------------------ commands
    def _on_cmd(self, msg: Float64, info: Any) -> None:
        rx = int(info.get("received_timestamp", 0)) if isinstance(info, dict) else 0
        if self.mode == "lockstep" and rx and rx < self._t_pub_ns:
            self.unsolicited_replies += 1  # answers no sample we are waiting on
            return
        v = msg.data
        if not finite_float(v):
            self.rejected_commands += 1
            self.get_logger().warning(f"rejected non-finite torque_cmd {v!r} (held the last good command)",
                                      throttle_duration_sec=5.0)
            self._replies.append(None)
        else:
            self._replies.append(float(v))
            self._last_good_cmd = float(v)
        self._last_cmd_wall = time.monotonic()

    def _fallback_torque(self) -> float:
        kind = self.get_parameter("fallback").value
        if kind == "zero":
            self._internal_live = False
            return 0.0
        if kind == "hold":
            self._internal_live = False
            return self.twin.torque_nm
        if self._internal is None or not self._internal_live:
            c = self.cfg.controller
            self._internal = PIController(ControllerConfig(strategy=c.strategy, kp=c.kp, ki=c.ki,
                                                           torque_limit_nm=c.torque_limit_nm,
                                                           control_period_s=self.period_s,
                                                           mobility=c.mobility, hp_tau_s=c.hp_tau_s),
                                          self.cfg.omega_set, self.cfg.string.ir_kg_m2, self.cfg.string.pipe_impedance)
            e = self.cfg.omega_set - self.twin.top_speed
            if c.ki > 0:  # bumpless: the integral carries the torque applied so far
                self._internal.z = (self.twin.torque_nm - c.kp * e) / c.ki
            self._internal_live = True
        return self._internal.update(self.twin.top_speed, self.period_s)

    def _limit(self, torque: float) -> float:
        lim = self.cfg.controller.torque_limit_nm
        if abs(torque) > lim:
            self.clamped_commands += 1
            return math.copysign(lim, torque)
        return torque

    def _trip(self, why: str) -> None:
        self.watchdog_trips += 1
        self.fallback_active = True
        self._sync = 0
        self.get_logger().warning(f"watchdog: {why}; fallback '{self.get_parameter('fallback').value}' "
                                  f"at t = {self.twin.t:.3f} s")
        self._publish_diagnostics()

    def _resume(self) -> None:
        self.fallback_active = False
        self._internal_live = False
        self.get_logger().info(f"controller answers again: closed loop resumed at t = {self.twin.t:.3f} s")
        self._publish_diagnostics()

    # ------------------------------------------------------------------ outputs
    def _publish_outputs(self, final: bool = False) -> None:
        tw = self.twin
        k = tw.steps
        self._sev.append(tw.bit_speed)
        if self.pub_clock is not None:
            ns = int(round(tw.t * 1e9))
            c = ClockMsg()
            c.clock.sec, c.clock.nanosec = divmod(ns, 1_000_000_000)
            if self._own_clock:
                self.get_clock().set_ros_time_override(RosTime(nanoseconds=ns))
            self.pub_clock.publish(c)
        self.pub_torque.publish(Float64(data=tw.torque_nm))
        if not final:  # the controller's input goes first; the DMM sample overlaps its reply
            self._t_pub_ns = time.time_ns()
            self._t_pub_wall = time.monotonic()
            self._replies = []
            self.pub_speed.publish(Float64(data=tw.top_speed))
        if k % self.dmm_every == 0:
            self.pub_bit.publish(Float64(data=tw.bit_speed))
            self.pub_tob.publish(Float64(data=tw.tob))
            self.pub_wob.publish(Float64(data=tw.wob_n))
            if self.mode == "realtime":  # wall-clock period statistics mean nothing in lock-step
                self.dmm_stats.mark(time.monotonic())
        if k and k % self.diag_every == 0:
            self._publish_diagnostics()

    def _step(self, torque: float) -> bool:
        try:
            self.twin.step(self._limit(torque))
        except BlowUpError as err:
            self._on_fault(str(err))
            return False
        return True

    def _on_fault(self, why: str) -> None:
        self.fault = f"{why} at t = {self.twin.t:.3f} s (step {self.twin.steps})"
        self.get_logger().error(f"FAULT: {self.fault}; holding, no more data published")
        self._publish_diagnostics()
        self._write_summary()
        if self._timer is not None:
            self._timer.cancel()
        self._hold_timer = self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)

    def severity(self) -> float:
        if len(self._sev) < 2:
            return float("nan")
        w = np.fromiter(self._sev, float)
        return float((w.max() - w.min()) / (2.0 * self.cfg.omega_set)) if self.cfg.omega_set > 0 else float("nan")

    def report(self) -> dict[str, Any]:
        wall = (self._wall_end or time.monotonic()) - self._wall0
        p50, p99, jmax = self.dmm_stats.jitter_ms()
        rtt = np.asarray(self._rtt) * 1e3 if self._rtt else np.zeros(1)
        return {
            "mode": self.mode,
            "sim_time_s": self.twin.t,
            "steps": self.twin.steps,
            "wall_s": wall,
            "realtime_factor": self.twin.t / wall if wall > 0 else 0.0,
            "wob_kn": self.twin.wob_n / 1e3,
            "set_speed_rpm": self.cfg.set_speed_rpm,
            "severity": self.severity(),
            "severity_window_s": (len(self._sev) - 1) * self.period_s,
            "fallback": self.get_parameter("fallback").value,
            "fallback_active": self.fallback_active,
            "watchdog_trips": self.watchdog_trips,
            "rejected_commands": self.rejected_commands,
            "unsolicited_replies": self.unsolicited_replies,
            "clamped_commands": self.clamped_commands,
            "late_commands": self.late_commands,
            "deadline_misses": self.deadline_misses,
            "slipped_periods": self.slipped_periods,
            "dmm_jitter_p50_ms": p50,
            "dmm_jitter_p99_ms": p99,
            "dmm_jitter_max_ms": jmax,
            "dmm_missed_periods": self.dmm_stats.missed,
            "reply_rtt_p50_ms": float(np.percentile(rtt, 50)),
            "reply_rtt_p99_ms": float(np.percentile(rtt, 99)),
            "complete": self.finished,
            "fault": self.fault,
        }

    def _publish_diagnostics(self) -> None:
        r = self.report()
        if self.fault:
            level, message = ERROR, f"fault: {self.fault}"
        elif self.fallback_active:
            level, message = WARN, f"fallback '{r['fallback']}': controller silent"
        elif self.mode == "realtime" and r["dmm_jitter_p99_ms"] > 2.0:
            level, message = WARN, "DMM stream jitter p99 above 2 ms"
        else:
            level, message = OK, "running"
        self.pub_diag.publish(diag_array(self, [diag_status(f"{self.get_name()}: plant", level, message, r,
                                                            hardware_id=f"drill_twin{self.get_namespace().rstrip('/')}")]))

    def _write_summary(self) -> None:
        path = self.get_parameter("summary_path").value
        if not path:
            return
        p = Path(path)
        tmp = p.with_name(p.name + ".tmp")
        tmp.write_text(json.dumps(self.report(), indent=2, default=str))
        os.replace(tmp, p)

    def on_exit(self) -> None:
        text = (f"plant done: t = {self.twin.t:.3f} s, severity {self.severity():.3f}, "
                f"watchdog trips {self.watchdog_trips}, rejected {self.rejected_commands}")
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

    def _controller_matched(self) -> bool:
        """The controller is matched both ways (and ``min_dmm_subscribers`` DMM readers)."""
        if self.pub_speed.get_subscription_count() < 1 or self.sub_cmd.get_publisher_count() < 1:
            return False
        if self.pub_bit.get_subscription_count() < self.get_parameter("min_dmm_subscribers").value:
            return False
        name = self.get_parameter("await_subscriber").value
        if name:
            topic = self.pub_bit.topic_name
            if not any(i.node_name == name for i in self.get_subscriptions_info_by_topic(topic)):
                return False
            return not self._unmatched()
        return True

    def _unmatched(self) -> list[str]:
        """Outputs with subscribers on the graph that our writer has not matched yet."""
        return [p.topic_name for p in self._outputs if p.get_subscription_count() < self.count_subscribers(p.topic_name)]

    def handshake(self, ex: Executor) -> bool:
        """Wait for a controller (matched both ways), then briefly for every subscriber on the graph.

        True when a controller is there; after ``startup_timeout_s`` without one, False (the
        run starts on the fallback). A subscriber that stays unmatched for 2 s (incompatible
        QoS, say) is warned about, not waited for.
        """
        timeout = self.get_parameter("startup_timeout_s").value
        deadline = time.monotonic() + timeout if timeout > 0 else None
        t0 = time.monotonic()
        next_log = t0 + 2.0

        def ready() -> bool:
            nonlocal next_log
            if time.monotonic() > next_log:
                self.get_logger().info(f"waiting for a controller on {self.sub_cmd.topic_name} "
                                       f"(and subscribers of {self.pub_speed.topic_name})")
                next_log += 10.0
            return self._controller_matched()

        ok = self._spin_until(ex, ready, deadline, 0.005)
        if not ok:
            self.get_logger().warning(f"no controller after {timeout:g} s: starting on the fallback")
        # every subscriber the graph knows of gets matched, so the first samples reach it;
        # polled twice a few ms apart so a subscriber discovered with the controller is seen too
        self._spin_until(ex, lambda: False, time.monotonic() + 0.01, 0.005)
        if not self._spin_until(ex, lambda: not self._unmatched(), time.monotonic() + 2.0, 0.005):
            self.get_logger().warning(f"starting with unmatched subscribers on {', '.join(self._unmatched())} "
                                      f"(incompatible QoS?)")
        if ok:
            self.get_logger().info(f"controller matched after {time.monotonic() - t0:.3f} s: starting")
        self._wall0 = time.monotonic()
        return ok

    def run(self, ex: Executor) -> int:
        matched = self.handshake(ex)
        if self.mode == "lockstep":
            return self._run_lockstep(ex, matched)
        return self._run_realtime(ex, matched)

    def _done(self) -> bool:
        return self.duration_steps is not None and self.twin.steps >= self.duration_steps

    def _run_lockstep(self, ex: Executor, matched: bool) -> int:
        if not matched:
            self.fallback_active = True
        first = True
        while not self._done():
            self._publish_outputs()
            if not self.fallback_active:
                timeout = self.get_parameter("reply_timeout_s").value
                if first:
                    timeout = max(timeout, 5.0)  # the controller may still be finishing its own matching
                    got = self._first_reply(ex, timeout)
                else:
                    got = self._spin_until(ex, lambda: bool(self._replies), time.monotonic() + timeout, 0.1)
                if got:
                    self._rtt.append(time.monotonic() - self._t_pub_wall)
                    v = self._replies[0]
                    torque = v if v is not None else self._last_good_cmd
                else:
                    self._trip(f"no torque_cmd reply within {timeout:g} s")
                    torque = self._fallback_torque()
            else:  # real-time pace: one control period per sample, newest reply wins
                self._spin_until(ex, lambda: False, self._t_pub_wall + self.period_s, self.period_s)
                n = len(self._replies)
                good = [v for v in self._replies if v is not None]
                self._sync = self._sync + 1 if n == 1 else 0
                torque = good[-1] if good else self._fallback_torque()
                if good:
                    self._internal_live = False
                if self._sync >= _SYNC_TO_RESUME:
                    self._resume()
            first = False
            if not self._step(torque):
                return self._hold(ex)
        self.finished = True
        self._publish_outputs(final=True)
        self._flush_outputs()
        return 0

    def _flush_outputs(self, budget_s: float = 0.3) -> None:
        """At the end of a run, give reliable subscribers up to ``budget_s`` to ack the last samples.

        Publication is asynchronous: a process that exits right after its last publish can
        take that sample with it. Acks follow the writer's heartbeats (seconds apart), so
        this mostly lets the send finish; a sample dropped and not yet repaired is lost.
        """
        self._wall_end = time.monotonic()
        end = time.monotonic() + budget_s
        for p in self._outputs:
            rem = end - time.monotonic()
            if rem <= 0:
                break
            if p.get_subscription_count():
                p.wait_for_all_acked(RosDuration(nanoseconds=int(rem * 1e9)))

    def _first_reply(self, ex: Executor, timeout: float) -> bool:
        """Wait for the reply to sample 0, re-sending the sample every 2 s if it got lost.

        (A controller may be slow to match our reader on a loaded machine; ours holds its
        reply until then and answers a re-sent sample once.)
        """
        deadline = time.monotonic() + timeout
        while True:
            if self._spin_until(ex, lambda: bool(self._replies), min(deadline, time.monotonic() + 2.0), 0.1):
                return True
            if time.monotonic() >= deadline:
                return False
            self.get_logger().info("no reply to the first top_drive/speed sample yet (a controller may hold it "
                                   "until a recorder is matched): re-sending it")
            self.pub_speed.publish(Float64(data=self.twin.top_speed))

    def _run_realtime(self, ex: Executor, matched: bool) -> int:
        self._publish_outputs()
        if matched and not self._first_reply(ex, max(self.get_parameter("reply_timeout_s").value, 5.0)):
            self.get_logger().warning("no reply to the first top_drive/speed sample: starting anyway")
        # the clock starts when the controller has answered once, as a drive is enabled
        self._last_cmd_wall = time.monotonic()
        self._rt_t0, self._rt_step0 = time.monotonic(), 0  # wall time of state 0 of this time base
        self._wall0 = self._rt_t0
        self._timer = self.create_timer(self.period_s, self._tick, clock=self._steady)
        self._spin_until(ex, lambda: self.finished or self.fault is not None, None, 0.1)
        if self.fault is not None:
            return self._hold(ex)
        self._flush_outputs()
        return 0

    def _tick(self) -> None:
        """Step as many periods as wall time says are due (catching up at most ``_MAX_CATCH_UP``)."""
        if self.finished or self.fault is not None:
            return
        now = time.monotonic()
        self.tick_stats.mark(now)
        due = self._rt_step0 + int((now - self._rt_t0) / self.period_s + 0.05) - self.twin.steps
        if due < 1:
            return
        if due > 1:
            self.deadline_misses += 1
        if due > _MAX_CATCH_UP:  # too far behind: let sim time slip rather than race
            self.slipped_periods += due - 1
            self._rt_t0, self._rt_step0 = now, self.twin.steps + 1
            due = 1
        for i in range(due):
            if not self._rt_step(now, first=i == 0):
                return
            if self._done():
                self.finished = True
                self._timer.cancel()
                self._publish_outputs(final=True)
                return
            self._publish_outputs()

    def _rt_step(self, now: float, first: bool) -> bool:
        good = [v for v in self._replies if v is not None]
        if good:
            if self.fallback_active:
                self._resume()
            torque = good[-1]
        else:
            if first and not self._replies:
                self.late_commands += 1
            if not self.fallback_active and now - self._last_cmd_wall > self.get_parameter("watchdog_timeout_s").value:
                self._trip(f"no torque_cmd for {now - self._last_cmd_wall:.3f} s")
            torque = self._fallback_torque() if self.fallback_active else self._last_good_cmd
        if good:
            self._internal_live = False
        return self._step(torque)

    def _hold(self, ex: Executor) -> int:
        """After a fault: exit 1 for a bounded run, else hold (diagnostics only) until stopped."""
        if self.duration_steps is not None:
            return 1
        self._spin_until(ex, lambda: False, None, 0.5)
        return 1


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, body=lambda node, ex: node.run(ex), on_exit=lambda node: node.on_exit(), args=args)


if __name__ == "__main__":
    sys.exit(main())
