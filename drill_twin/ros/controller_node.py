"""``controller_node``: the top-drive speed controller (stiff, SoftSpeed or ZTorque).

Runs :meth:`drill_twin.core.controllers.PIController.update` (sampled, zero-order hold)
once for every ``top_drive/speed`` [rad/s] sample it receives and publishes exactly one
``top_drive/torque_cmd`` [N m] in reply: that one rule makes it work unchanged in
lock-step and in real time. ZTorque also reads ``top_drive/torque`` [N m, applied].
The sample period is the configured control period (``control_rate_hz``), which is the
plant's sim-time step in both modes.

Parameters come from the shared schema: strategy, gains, set speed, torque limit (all
changeable while running; a set-speed change is bumpless, a gain or strategy change
restarts the integral so the torque carries on), and the string's Ir and pipe impedance
(read-only, ZTorque and the sampled-stability check need them). The node warns when
the control period is too long for the gains (KP dt / Ir >= 1.5; unstable at 2).
A non-finite speed sample is rejected and counted; the reply then holds the last torque.

The node spins on rclpy's EventsExecutor (``rclpy.experimental``; the SingleThreadedExecutor where
an rclpy has none): a sample's callback runs, and its reply goes out, as the sample arrives, with
no wait set rebuilt for every message. Side by side in lock-step this halved the reply's round
trip (``benchmarks/bench_ros.py --only lockstep --baseline DIR``).
"""

from __future__ import annotations

import gc
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.msg import SetParametersResult
from std_msgs.msg import Float64

from ..config import TwinConfig
from ..core.controllers import PIController, check_sampled_stability
from ..core.plant import substeps_per_period
from ..core.plugin import PLUGIN_STRATEGY, SampleLaw, plugin_values
from ..core.simulate import make_controller
from ..errors import ConfigError
from ..params import change_error
from ..runtime.warm import warm_controller
from .. import topics
from .common import (CONTROL_QOS, DIAGNOSTICS_QOS, ERROR, OK, RT_PRIORITY_PARAM, WARN, NodeParam, PeriodStats, accept,
                     apply_rt_priority, build_config,
                     declare_node_params, declare_schema_params, diag_array, diag_status, finite_float, live_values,
                     reject, run_node, spin_once)

__all__ = ["ControllerNode", "CONTROLLER_SCHEMA_PARAMS", "CONTROLLER_RUNTIME_PARAMS", "main"]

CONTROLLER_SCHEMA_PARAMS: tuple[str, ...] = (
    "string_config_file", "n_pipe_elements", "ir_kg_m2", "set_speed_rpm", "dt_s", "control_rate_hz",
    "command_delay_periods", "strategy", "torque_limit_nm", "stiff.kp", "stiff.ki", "softspeed.kp", "softspeed.ki",
    "ztorque.kp", "ztorque.ki", "ztorque.mobility", "ztorque.hp_tau_s",
)
CONTROLLER_RUNTIME_PARAMS: tuple[str, ...] = (
    "set_speed_rpm", "strategy", "torque_limit_nm", "stiff.kp", "stiff.ki", "softspeed.kp", "softspeed.ki",
    "ztorque.kp", "ztorque.ki", "ztorque.mobility", "ztorque.hp_tau_s",
)
CONTROLLER_NODE_PARAMS: tuple[NodeParam, ...] = (
    NodeParam("diagnostics_period_s", 1.0, "publish /diagnostics every this much (sim) time", "s", 0.01, 3600.0,
              read_only=True),
    NodeParam("plugin", "", "plug-in law PATH.py:make_law or module:attr, run when strategy is 'plugin' "
              "(its gains: stiff.kp/stiff.ki)", read_only=True),
    RT_PRIORITY_PARAM,
    NodeParam("await_subscriber", "", "advertise top_drive/torque_cmd only once the node of this name (e.g. recorder; "
              "several: comma-separated) subscribes to it (at most 5 s), and reply once every subscriber on the "
              "graph is matched; '' = only the plant", read_only=True),
)
_HOLD_MAX_S = 5.0
_GAP_S = 0.2  # a sample after this long without one starts a new exchange (a new plant, a restart)
_STALL_LOG_S = 0.05  # real time: a gap between samples this long is logged (five 100 Hz periods)
_MATCH_WAIT_S = 2.0  # at most this long a reply waits for our writer to match every reader on the graph


class ControllerNode(Node):
    """One PI top-drive controller answering each top-speed sample with one torque command."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("controller_node", **kwargs)
        declare_schema_params(self, CONTROLLER_SCHEMA_PARAMS, CONTROLLER_RUNTIME_PARAMS)
        declare_node_params(self, CONTROLLER_NODE_PARAMS)
        self.cfg: TwinConfig = build_config(plugin_values(live_values(self, CONTROLLER_SCHEMA_PARAMS)))
        self.period_s = substeps_per_period(self.cfg.controller.control_period_s, self.cfg.dt_s) * self.cfg.dt_s
        self.ctrl: PIController = make_controller(self.cfg)
        self.plugin: SampleLaw | None = self._load_plugin()
        self.stability_warning = self._check_stability()
        self.warm_s: float | None = None  # seconds the law's kernel took to compile or load (main(), before spinning)
        self.rt_priority = 0  # the SCHED_FIFO priority applied before spinning (rt_priority, real time only)
        self.replies = 0
        self.rejected_inputs = 0
        self.deadline_misses = 0
        self._applied: float | None = None
        self._last_torque = 0.0
        self._last_w: float | None = None
        self._held: float | None = None
        self._released = False
        self._hold_t0: float | None = None
        self._last_sample_wall: float | None = None
        self._exchange_samples = 0  # samples since the exchange started (a plant starting or restarting)
        self._need_all = False  # the held sample starts an exchange: reply once every reader is matched
        self._need_since = 0.0
        self.speed_stats = PeriodStats(self.period_s)
        # torque first: when both samples of a period are ready, the applied torque is read first
        self.sub_torque = self.create_subscription(Float64, topics.TOP_TORQUE, self._on_torque, CONTROL_QOS)
        # With await_subscriber, top_drive/torque_cmd is only advertised once that node (a
        # recorder) is on our graph: the plant, which waits for our writer, starts no sooner.
        self.pub_cmd = None if self.get_parameter("await_subscriber").value else self._advertise()
        self.sub_speed = self.create_subscription(Float64, topics.TOP_SPEED, self._on_speed, CONTROL_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.create_timer(self.get_parameter("diagnostics_period_s").value, self._publish_diagnostics)
        self._retry_timer = self.create_timer(0.02, self._retry, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        c = self.cfg.controller
        self.get_logger().info(f"controller: {c.strategy} KP {c.kp:g} N m s/rad, KI {c.ki:g} N m/rad, "
                               f"set speed {self.cfg.set_speed_rpm:g} rpm, period {self.period_s * 1e3:g} ms, "
                               f"command delay {c.delay_periods} periods")

    def _check_stability(self) -> str | None:
        w = check_sampled_stability(self.cfg.controller, self.cfg.string.ir_kg_m2)
        if w:
            self.get_logger().warning(w)
        return w

    # ------------------------------------------------------------------ parameters
    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        why = change_error((p.name, p.value) for p in params)
        if why is None:
            try:
                build_config(plugin_values(live_values(self, CONTROLLER_SCHEMA_PARAMS, params)))
            except ConfigError as err:
                why = str(err)
        return accept() if why is None else reject(why)

    def _apply(self, params: list[Parameter]) -> None:
        names = {p.name for p in params} & set(CONTROLLER_SCHEMA_PARAMS)
        if not names:
            return
        old = self.ctrl
        self.cfg = build_config(plugin_values(live_values(self, CONTROLLER_SCHEMA_PARAMS)))
        if names == {"set_speed_rpm"}:
            old.set_speed(self.cfg.omega_set)  # bumpless
        elif names <= {"set_speed_rpm", "torque_limit_nm"}:
            old.set_speed(self.cfg.omega_set)
            old.set_torque_limit(self.cfg.controller.torque_limit_nm)  # the compiled coefficients too
        else:  # new law: carry the torque on through the integral
            new = make_controller(self.cfg)
            self.plugin = self._load_plugin()
            if old._prev_w is not None:
                new.take_over(self._last_torque, old._prev_w, self.period_s)
            new.lp, new._prev_w, new._prev_torque = old.lp, old._prev_w, old._prev_torque
            self.ctrl = new
        self.stability_warning = self._check_stability()
        self.get_logger().info(f"parameters changed ({', '.join(sorted(names))}): {self.cfg.controller.strategy}, "
                               f"set speed {self.cfg.set_speed_rpm:g} rpm")

    # ------------------------------------------------------------------ the loop
    def _on_torque(self, msg: Float64) -> None:
        if finite_float(msg.data):
            self._applied = float(msg.data)

    def _on_speed(self, msg: Float64) -> None:
        now = time.monotonic()
        first = self._exchange_samples < 2  # the interval 0 -> 1 of an exchange spans the plant's first-reply
        if first and self._last_sample_wall is not None and now - self._last_sample_wall > _GAP_S:
            self.speed_stats.reset_origin()  # wait and its discovery settle (real time): no control period
        self.speed_stats.mark(now)
        iv = self.speed_stats.last_interval_s
        if iv is not None and iv > 1.5 * self.period_s and not self.use_sim_time() and not first:
            self.deadline_misses += 1
            if iv > _STALL_LOG_S:
                # says which way a real-time loop stalled: the samples came late here (the plant or the
                # transport to us), or, when the plant's watchdog trips without this line, our replies
                self.get_logger().warning(f"no top_drive/speed sample for {iv * 1e3:.0f} ms (the plant or the "
                                          "transport stalled; each reply waits for its sample)",
                                          throttle_duration_sec=1.0)
        # held until our writer is matched: a sample re-sent meanwhile replaces it, so the
        # law runs once per sample the plant is waiting on
        if self._last_sample_wall is None or now - self._last_sample_wall > _GAP_S:
            # the first sample of an exchange (a plant starting or restarting): its sender's reader
            # may not be matched by our writer yet, and a reply sent before that would be lost
            self._need_all, self._need_since = True, now
            self._exchange_samples = 0
        self._exchange_samples += 1
        self._last_sample_wall = now
        self._held = msg.data
        if self._ready():
            self._answer()
        elif self._retry_timer.is_canceled():
            self._retry_timer.reset()

    def _answer(self) -> None:
        w, self._held = self._held, None
        if w is None:
            return
        if not finite_float(w):
            self.rejected_inputs += 1
            self.get_logger().warning(f"rejected non-finite top_drive/speed {w!r} (reply holds the last torque)",
                                      throttle_duration_sec=5.0)
            torque = self._last_torque
        else:
            torque = self._plugin_torque(float(w)) if self.plugin is not None else None
            if torque is None:
                applied = self._applied if self.ctrl.cfg.strategy == "ztorque" else None
                torque = self.ctrl.update(float(w), self.period_s, applied_torque=applied)
            self._last_w = float(w)
        self._last_torque = torque
        self.pub_cmd.publish(Float64(data=torque))
        self.replies += 1

    def _load_plugin(self) -> SampleLaw | None:
        """The plug-in law when ``strategy`` is 'plugin' (None otherwise, or when it cannot load: then the
        stiff PI runs and the error is logged)."""
        if self.get_parameter("strategy").value != PLUGIN_STRATEGY:
            return None
        spec = str(self.get_parameter("plugin").value)
        try:
            if not spec:
                raise ConfigError("strategy 'plugin' needs -p plugin:=PATH.py:make_law")
            law = SampleLaw(spec, self.cfg)
        except ConfigError as err:
            self.get_logger().error(f"{err}; running the stiff PI instead")
            return None
        self.get_logger().info(f"controller: plug-in law {law.spec}")
        return law

    def _plugin_torque(self, w: float) -> float | None:
        """One sample of the plug-in law (the command held over the last period goes in); None when
        the law fails (logged; the built-in PI answers this sample)."""
        assert self.plugin is not None
        try:
            return self.plugin.update(w, self._last_torque)
        except ConfigError as err:
            self.rejected_inputs += 1
            self.get_logger().error(f"{err}; the stiff PI answers", throttle_duration_sec=5.0)
            return None

    def use_sim_time(self) -> bool:
        return bool(self.get_parameter("use_sim_time").value)

    def _advertise(self) -> Any:
        return self.create_publisher(Float64, topics.TORQUE_CMD, CONTROL_QOS,
                                     event_callbacks=PublisherEventCallbacks(matched=self._on_matched))

    def _ready(self) -> bool:
        """Our writer exists (see ``await_subscriber``) and matches the plant and that node."""
        if self.pub_cmd is None:
            return False
        n = self.pub_cmd.get_subscription_count()
        if n < 1:
            return False
        topic = self.pub_cmd.topic_name
        if not self._released:
            name = self.get_parameter("await_subscriber").value
            if not name or n >= self.count_subscribers(topic) or time.monotonic() - self._hold_t0 > 2 * _HOLD_MAX_S:
                self._released = True
            else:
                return False
        if self._need_all:  # only at the start of an exchange: a graph query costs tens of microseconds
            if n < self.count_subscribers(topic) and time.monotonic() - self._need_since <= _MATCH_WAIT_S:
                return False
            self._need_all = False
        return True

    def _retry(self) -> None:
        """Until the first reply: advertise once the awaited node shows up (at most 5 s), answer when matched."""
        if self.pub_cmd is None:
            name = self.get_parameter("await_subscriber").value
            topic = self.resolve_topic_name(topics.TORQUE_CMD)
            if self._hold_t0 is None:
                self._hold_t0 = time.monotonic()
            names = {v.strip() for v in name.split(",") if v.strip()}  # one node or several, comma-separated
            seen = names <= {i.node_name for i in self.get_subscriptions_info_by_topic(topic)}
            if not seen and time.monotonic() - self._hold_t0 <= _HOLD_MAX_S:
                return
            if not seen:
                self.get_logger().warning(f"no {name} on {topic} after {_HOLD_MAX_S:g} s: advertising anyway")
            self.pub_cmd = self._advertise()
        if self._held is not None and self._ready():
            self._answer()
        if self._released and self._held is None:
            self._retry_timer.cancel()

    def _on_matched(self, info: Any) -> None:
        if self._held is not None and self._ready():
            self._answer()

    def _publish_diagnostics(self) -> None:
        p50, p99, jmax = self.speed_stats.jitter_ms()
        values = {
            "strategy": self.ctrl.cfg.strategy, "kp": self.ctrl.cfg.kp, "ki": self.ctrl.cfg.ki,
            "plugin": self.plugin.spec if self.plugin is not None else "",
            "set_speed_rpm": self.cfg.set_speed_rpm, "control_period_s": self.period_s,
            "replies": self.replies, "rejected_inputs": self.rejected_inputs,
            "deadline_misses": self.deadline_misses, "speed_jitter_p50_ms": p50, "speed_jitter_p99_ms": p99,
            "speed_jitter_max_ms": jmax, "stability_warning": self.stability_warning or "",
            "torque_limit_nm": self.ctrl.cc.limit, "command_delay_periods": self.cfg.controller.delay_periods,
        }
        unstable = bool(self.stability_warning) and "UNSTABLE" in self.stability_warning
        level = ERROR if unstable else WARN if self.stability_warning else OK
        msg = self.stability_warning or "running"
        self.pub_diag.publish(diag_array(self, [diag_status(f"{self.get_name()}: controller", level, msg, values,
                                                            hardware_id=f"drill_twin{self.get_namespace().rstrip('/')}")]))


    def on_exit(self) -> None:
        """Before the process goes: let every reader acknowledge the last replies (at most 5 s).

        After SIGINT/SIGTERM the context is already shut down and nothing can be acknowledged."""
        if not rclpy.ok(context=self.context):
            return
        if self.pub_cmd is not None and self.pub_cmd.get_subscription_count():
            from rclpy.duration import Duration

            if not self.pub_cmd.wait_for_all_acked(Duration(seconds=5)):
                sys.stderr.write(f"warning: [{self.get_name()}] not every reader acknowledged the last torque_cmd\n")


def _events_executor(node: ControllerNode, ex: Any) -> Any:
    """rclpy's EventsExecutor in place of ``ex`` (each sample's callback runs as its message arrives,
    with no wait set rebuilt per message); ``ex`` itself when this rclpy has none."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return ex
    ex.remove_node(node)
    events = EventsExecutor(context=node.context)
    events.add_node(node)
    return events


def _warm_then_spin(node: ControllerNode, ex: Any) -> None:
    node.warm_s = warm_controller(node.cfg, node.period_s)  # before the first sample is answered
    node.get_logger().info(f"kernels ready in {node.warm_s:.2f} s (compiled or loaded before the first sample)")
    ex = _events_executor(node, ex)
    node.rt_priority = apply_rt_priority(node, not node.use_sim_time())  # the executor's threads too
    # everything made at start-up (modules, kernels, the node) out of the collector's reach: a full
    # collection of that heap takes 120-140 ms here (docs/ros.md), which in a run is replies missed for
    # longer than the real-time plant's 0.2 s watchdog on a busy machine; young objects are still collected
    gc.collect()
    gc.freeze()
    while True:
        spin_once(node, ex, 0.5)


def main(args: list[str] | None = None) -> int:
    return run_node(ControllerNode, body=_warm_then_spin, on_exit=lambda node: node.on_exit(), args=args)


if __name__ == "__main__":
    sys.exit(main())
