"""``estimator_node``: the live twin that follows the rig from its surface data.

Reads only ``top_drive/torque`` [N m, applied over the period that ended] and
``top_drive/speed`` [rad/s] (remap them to a rig's topics: ``-r top_drive/speed:=/rig/rpm_si``)
and runs :class:`drill_twin.core.estimation.EnsembleEstimator` once per surface sample; every
``control_rate_hz / dmm_rate_hz`` samples it publishes ``estimate/bit_speed`` and
``estimate/bit_speed_std`` [rad/s], ``estimate/tob`` [N m] and ``estimate/severity`` [-] (over
the last ``severity_window_s``); ``/diagnostics`` each second.

Pairing (:mod:`drill_twin.runtime.pairing`): each speed goes with the latest torque published
before it (the writers' source timestamps), whatever order the two topics arrive in and however
far one runs ahead of the other (a loss is decided from their order, not from a count). A torque whose
speed was lost, and a speed whose torque was lost, are periods forecast without an update; sample
0 re-sent (while the plant waits for its first reply) is not a new period. A non-finite torque or
speed is rejected and counted: that period is forecast with the last torque, without an update.
The node never steps the plant and never publishes on its topics.
"""

from __future__ import annotations

import copy
import math
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64

from .. import topics
from ..config import TwinConfig
from ..core.estimation import EnsembleEstimator, EstimatorConfig, can_join
from ..core.plant import substeps_per_period
from ..runtime.pairing import SurfacePairer
from .common import (CONTROL_QOS, DIAGNOSTICS_QOS, DMM_QOS, OK, WARN, NodeParam, build_config, declare_node_params,
                     declare_schema_params, diag_array, diag_status, finite_float, live_values, run_node, spin_once)

__all__ = ["EstimatorNode", "ESTIMATOR_SCHEMA_PARAMS", "ESTIMATOR_NODE_PARAMS", "ESTIMATE_TOPICS", "main"]

ESTIMATE_TOPICS = topics.ESTIMATE_TOPICS

# the model: string, law, coupled process, operating point, rates (all read-only)
ESTIMATOR_SCHEMA_PARAMS: tuple[str, ...] = (
    "string_config_file", "n_pipe_elements", "ir_kg_m2", "wob_kn", "set_speed_rpm", "bitrock_law", "a0", "a1", "a2",
    "a3", "mu_s", "mu_c", "v_s_rad_s", "viscous_s_rad", "gamma_s_rad", "mu_min", "sign_eps_rad_s", "nu1", "nu2",
    "a0m", "seed", "dt_s", "control_rate_hz", "dmm_rate_hz", "strategy", "stiff.kp", "stiff.ki", "softspeed.kp",
    "softspeed.ki", "ztorque.kp", "ztorque.ki", "ztorque.mobility", "ztorque.hp_tau_s",
)
_D = EstimatorConfig()
ESTIMATOR_NODE_PARAMS: tuple[NodeParam, ...] = (
    NodeParam("members", _D.members, "ensemble members (all advanced together by the compiled step)", "", 2, 4096,
              read_only=True),
    NodeParam("speed_noise_rad_s", _D.speed_noise_rad_s, "std of the top-speed observation error (mostly model "
              "error)", "rad/s", 1e-6, 1e3, read_only=True),
    NodeParam("rock_walk_per_sqrt_s", _D.rock_walk_per_sqrt_s, "random walk of the rock-strength offset",
              "1/sqrt(s)", 1e-9, 1.0, read_only=True),
    NodeParam("severity_window_s", _D.severity_window_s, "window of estimate/severity", "s", 0.1, 3600.0,
              read_only=True),
    NodeParam("join_after_s", 0.0, "skip the surface samples of this much time before the filter starts (a run's "
              "spin-up); it starts then at the first top speed of at least half the set speed", "s", 0.0, 1e6,
              read_only=True),
    NodeParam("diagnostics_period_s", 1.0, "publish /diagnostics every this much wall time", "s", 0.01, 3600.0,
              read_only=True),
)


def _stamp(info: Any) -> int:
    """The writer's source timestamp [ns] of a message (0 when rclpy gives none)."""
    if isinstance(info, dict):
        return int(info.get("source_timestamp", 0))
    return int(getattr(info, "source_timestamp", 0) or 0)


class EstimatorNode(Node):
    """The ensemble of stochastic twins, fed by the surface topics, publishing the downhole estimate."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("estimator_node", **kwargs)
        declare_schema_params(self, ESTIMATOR_SCHEMA_PARAMS)
        declare_node_params(self, ESTIMATOR_NODE_PARAMS)
        values = live_values(self, ESTIMATOR_SCHEMA_PARAMS)
        values["stochastic"] = True  # the coupled process is the filter's process noise (nu1, nu2, a0m)
        self.cfg: TwinConfig = build_config(values)
        p = self.get_parameter
        self.period_s = substeps_per_period(self.cfg.controller.control_period_s, self.cfg.dt_s) * self.cfg.dt_s
        self.ecfg = EstimatorConfig(members=int(p("members").value), seed=int(self.cfg.seed),
                                    speed_noise_rad_s=float(p("speed_noise_rad_s").value),
                                    rock_walk_per_sqrt_s=float(p("rock_walk_per_sqrt_s").value),
                                    severity_window_s=float(p("severity_window_s").value))
        t0 = time.perf_counter()
        self.est = EnsembleEstimator(self.cfg, self.ecfg, self.period_s)
        copy.deepcopy(self.est).step(0.0, 0.0)  # compile or load every kernel before the first sample
        self.warm_s = time.perf_counter() - t0
        self.publish_every = max(1, int(round(1.0 / (self.cfg.dmm_rate_hz * self.period_s))))
        self.skip = int(round(float(p("join_after_s").value) / self.period_s))
        self.joined = False
        self.seen = 0  # surface samples received (paired torque + speed, or an unpaired torque)
        self.updates = 0
        self.forecasts_only = 0
        self.rejected_inputs = 0
        self.step_ms_max = 0.0
        self._step_s_sum = 0.0
        self.pairer = SurfacePairer(time.monotonic)  # runtime.pairing: each speed with its period's torque
        self.last = None
        self.sub_torque = self.create_subscription(Float64, topics.TOP_TORQUE, self._on_torque, CONTROL_QOS)
        # the speed reader last: a plant awaiting it (await_subscriber estimator_node:top_drive/speed)
        # has discovered the torque reader by then (a participant announces its readers in order)
        self.sub_speed = self.create_subscription(Float64, topics.TOP_SPEED, self._on_speed, CONTROL_QOS)
        self.pubs = [self.create_publisher(Float64, name, DMM_QOS) for name in ESTIMATE_TOPICS]
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.create_timer(float(p("diagnostics_period_s").value), self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"estimator: {self.ecfg.members} members, surface period {self.period_s * 1e3:g} ms, "
                               f"publishing every {self.publish_every} samples; kernels ready in {self.warm_s:.2f} s")

    # ------------------------------------------------------------------ the samples
    def _on_torque(self, msg: Float64, info: Any) -> None:
        self._on_input("top_drive/torque", self.pairer.torque, msg, info)

    def _on_speed(self, msg: Float64, info: Any) -> None:
        self._on_input("top_drive/speed", self.pairer.speed, msg, info)

    def _on_input(self, topic: str, push: Any, msg: Float64, info: Any) -> None:
        """One message of ``topic`` to the pairer (None when rejected); each period it completes to the filter."""
        ok = finite_float(msg.data)
        if not ok:
            self._reject(topic, msg.data)
        for sample in push(_stamp(info), float(msg.data) if ok else None):
            self._sample(sample.torque_nm, sample.speed_rad_s)

    def _reject(self, topic: str, value: Any) -> None:
        self.rejected_inputs += 1
        self.get_logger().warning(f"rejected non-finite {topic} {value!r} (that period is forecast without an "
                                  f"update)", throttle_duration_sec=5.0)

    def _sample(self, torque: float, speed: float | None) -> None:
        self.seen += 1
        if self.seen <= self.skip:
            return
        if not self.joined:  # the first sample of a running rig starts the filter (core.estimation.can_join)
            if speed is None or not can_join(speed, self.cfg.omega_set):
                return
            self.joined = True
            self.get_logger().info(f"joined at sample {self.seen - 1} (top speed {speed:.3f} rad/s)")
        t0 = time.perf_counter()
        try:
            e = self.est.step(torque, speed)
        except FloatingPointError as err:  # every member blew up: start again from the prior
            self.get_logger().error(f"{err}; restarting the ensemble from the prior")
            self.est = EnsembleEstimator(self.cfg, self.ecfg, self.period_s)
            return
        dt = time.perf_counter() - t0
        self._step_s_sum += dt
        self.step_ms_max = max(self.step_ms_max, dt * 1e3)
        if speed is None:
            self.forecasts_only += 1
        else:
            self.updates += 1
        self.last = e
        if (self.seen - 1) % self.publish_every == 0:  # sample k = seen - 1: the plant's DMM steps when joined at 0
            vals = (e.bit_speed_rad_s, e.bit_speed_std_rad_s, e.tob_nm, e.severity)
            for pub, v in zip(self.pubs, vals):
                pub.publish(Float64(data=float(v)))

    # ------------------------------------------------------------------ health
    def _publish_diagnostics(self) -> None:
        n = self.updates + self.forecasts_only
        e = self.last
        values = {
            "members": self.ecfg.members, "samples": self.seen, "updates": self.updates,
            "forecasts_only": self.forecasts_only, "rejected_inputs": self.rejected_inputs,
            "ignored_speeds": self.pairer.ignored_speeds, "stalled_inputs": self.pairer.stalled,
            "step_ms_mean": (1e3 * self._step_s_sum / n) if n else math.nan, "step_ms_max": self.step_ms_max,
            "rock_factor": e.rock_factor if e is not None else math.nan,
            "rock_factor_std": e.rock_factor_std if e is not None else math.nan,
            "bit_speed_std_rad_s": e.bit_speed_std_rad_s if e is not None else math.nan,
        }
        slow = n > 0 and self._step_s_sum / n > self.period_s
        level = WARN if (self.rejected_inputs or slow) else OK
        msg = ("slower than the surface rate" if slow else
               f"{self.rejected_inputs} inputs rejected" if self.rejected_inputs else
               "waiting for top_drive/torque and top_drive/speed" if e is None else "following")
        hw = f"drill_twin{self.get_namespace().rstrip('/')}"
        self.pub_diag.publish(diag_array(self, [diag_status(f"{self.get_name()}: estimator", level, msg, values,
                                                            hardware_id=hw)]))


def _spin(node: EstimatorNode, ex: Any) -> None:
    while True:
        spin_once(node, ex, 0.5)


def main(args: list[str] | None = None) -> int:
    return run_node(EstimatorNode, body=_spin, args=args)


if __name__ == "__main__":
    sys.exit(main())
