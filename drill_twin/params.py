"""The single schema of every parameter: name, type, default, unit, bounds, description.

``config/twin.yaml``, the ROS nodes' declared parameters (descriptors, ranges) and the
CLIs' ``--config`` all come from this table. No ROS import here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

__all__ = ["ParamSpec", "PARAMS", "PARAMS_BY_NAME", "defaults", "change_error", "STRATEGIES", "NODE_ONLY_PARAMS", "ROS_PARAMS", "TABLE3_CP", "TABLE4_CP"]

STRATEGIES = ("stiff", "softspeed", "ztorque")

#: The paper's coupled-process parameters (Table 3: calibrated; Table 4: severer). The schema's
#: nu1/nu2/a0m defaults are Table 3, and drill_twin.config.TABLE3/TABLE4 are built from these.
TABLE3_CP = {"nu1": 0.3220, "nu2": 0.0368, "a0m": 0.2150}
TABLE4_CP = {"nu1": 0.0317, "nu2": 0.0167, "a0m": 0.2290}


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    unit: str = ""
    min: float | None = None
    max: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()

    @property
    def type(self) -> type:
        return type(self.default)


_P = ParamSpec
PARAMS: tuple[ParamSpec, ...] = (
    _P("string_config_file", "", "drill-string YAML (Table 1 layout); '' = packaged config/drill_string.yaml", read_only=True),
    _P("n_pipe_elements", 15, "number of equal drill-pipe elements", "-", 1, 200, read_only=True),
    _P("ir_kg_m2", 900.0, "top-drive (rotary system) inertia; inferred, the paper does not state it", "kg m^2", 1e-6, 1e5, read_only=True),
    _P("wob_kn", 245.0, "weight on bit", "kN", 0.0, 2000.0),
    _P("set_speed_rpm", 120.0, "top-drive set speed", "rpm", 0.0, 400.0),
    _P("a0", 0.2290, "bit-rock a0 (Eq. 5)", "-", 0.0, 10.0),
    _P("a1", 0.4687, "bit-rock a1 (Eq. 5)", "s/rad", 0.0, 5.0),
    _P("a2", 8.0031, "bit-rock a2 (Eq. 5)", "s/rad", 0.0, 15.0),
    _P("a3", 4.2250, "bit-rock a3 (Eq. 5)", "s^2/rad^2", 0.0, 10.0),
    _P("bitrock_law", "eq5", "bit-rock law: the paper's Eq. 5, exponential Stribeck decay, or linear velocity weakening",
       choices=("eq5", "stribeck", "linear")),
    _P("mu_s", 0.5, "static friction coefficient at rest (stribeck, linear laws)", "-", 0.0, 10.0),
    _P("mu_c", 0.25, "Coulomb (high-speed) friction coefficient (stribeck law)", "-", 0.0, 10.0),
    _P("v_s_rad_s", 5.0, "Stribeck decay speed (stribeck law)", "rad/s", 1e-6, 1e3),
    _P("viscous_s_rad", 0.0, "viscous friction coefficient per rad/s (stribeck law)", "s/rad", 0.0, 10.0),
    _P("gamma_s_rad", 0.02, "velocity-weakening slope per rad/s (linear law)", "s/rad", 0.0, 10.0),
    _P("mu_min", 0.2, "floor of the weakened friction coefficient (linear law)", "-", 0.0, 10.0),
    _P("sign_eps_rad_s", 0.05, "sgn(w) regularised as tanh(w/eps) (stribeck, linear laws); its slope at rest "
       "Wob R mu_s / eps must suit the step dt_s", "rad/s", 1e-6, 10.0),
    _P("stochastic", False, "stochastic bit-rock (coupled process, Eq. 14-18)"),
    _P("nu1", TABLE3_CP["nu1"], "CP nu1 (Table 3)", "s^2/rad^2", 1e-9, 100.0),
    _P("nu2", TABLE3_CP["nu2"], "CP nu2 (Table 3); must satisfy nu2 < sqrt(2 nu1)", "s/rad", 1e-9, 100.0),
    _P("a0m", TABLE3_CP["a0m"], "CP mean a0 (Table 3)", "-", 0.0, 10.0),
    _P("seed", 0, "random seed of the stochastic bit-rock", "-", 0, 2**31 - 1, read_only=True),
    _P("dt_s", 0.001, "integrator step (stochastic Heun)", "s", 1e-5, 0.01, read_only=True),
    _P("control_rate_hz", 100.0, "top-drive control / top_drive/speed rate", "Hz", 1.0, 1000.0, read_only=True),
    _P("command_delay_periods", 0, "latency rule: the command answering top_drive/speed sample k is applied over "
       "control period k + this (0: the period that sample starts); offline the same", "-", 0, 100, read_only=True),
    _P("dmm_rate_hz", 50.0, "downhole DMM stream rate", "Hz", 1.0, 1000.0, read_only=True),
    _P("strategy", "stiff", "top-drive controller", choices=STRATEGIES),
    _P("torque_limit_nm", 0.0, "drive torque limit with anti-windup; 0 = unlimited", "N m", 0.0, 1e7),
    _P("stiff.kp", 120e3, "stiff PI proportional gain", "N m s/rad", 0.0, 1e8),
    _P("stiff.ki", 120e3, "stiff PI integral gain", "N m/rad", 0.0, 1e8),
    _P("softspeed.kp", 1860.0, "SoftSpeed KP (paper Eq. 13)", "N m s/rad", 0.0, 1e8),
    _P("softspeed.ki", 611.0, "SoftSpeed KI (paper Eq. 13)", "N m/rad", 0.0, 1e8),
    _P("ztorque.kp", 120e3, "ZTorque inner PI KP", "N m s/rad", 0.0, 1e8),
    _P("ztorque.ki", 120e3, "ZTorque inner PI KI", "N m/rad", 0.0, 1e8),
    _P("ztorque.mobility", 0.25, "ZTorque mobility a (torque feedback weight)", "-", 0.0, 1.0),
    _P("ztorque.hp_tau_s", 20.0, "ZTorque high-pass time constant", "s", 0.1, 1000.0),
)
PARAMS_BY_NAME: dict[str, ParamSpec] = {p.name: p for p in PARAMS}


def defaults() -> dict[str, Any]:
    """All parameters at their defaults, as a flat dict."""
    return {p.name: p.default for p in PARAMS}


def change_error(changes: Iterable[tuple[str, Any]], specs: Mapping[str, ParamSpec] | None = None) -> str | None:
    """Why a running node refuses a batch of parameter changes ``(name, value)``, or None.

    A float must be finite; a parameter whose spec (``specs``, default the schema) has choices
    takes one of them. Types and ranges are the declared descriptors' check (rclpy's), and the
    configuration a change of the physics builds is the node's (``build_config``)."""
    specs = PARAMS_BY_NAME if specs is None else specs
    for name, value in changes:
        if isinstance(value, float) and not math.isfinite(value):
            return f"{name} must be finite, got {value}"
        spec = specs.get(name)
        if spec is not None and spec.choices and value not in spec.choices:
            return f"{name} '{value}': choose one of {', '.join(spec.choices)}"
    return None


#: Parameters ROS itself gives every node (a params file may set them; they are not the twin's).
ROS_PARAMS = frozenset({"use_sim_time", "start_type_description_service", "start_parameter_event_publisher"})

#: Names a params file may hold besides the schema: ROS's own and the nodes' own parameters
#: (plant_node, controller_node, recorder_node; test_config checks the nodes declare no other).
#: The config loaders accept these unchecked; any other unknown name is an error.
NODE_ONLY_PARAMS = ROS_PARAMS | frozenset({
    "mode", "reply_timeout_s", "watchdog_timeout_s", "fallback", "duration_s", "startup_timeout_s",
    "min_dmm_subscribers", "await_subscriber", "summary_path", "severity_window_s", "diagnostics_period_s",
    "flush_period_s", "discovery_period_s", "discovery_warn_s", "queue_depth",
    "max_torque_cmd_nm", "ack_timeout_s", "discovery_settle_s",  # plant_node
    "top_drive_mode", "max_speed_ref_rad_s",  # plant_node: torque or speed commands, the speed reference's bound
    "plugin",  # controller_node's plug-in law
    "monitor_period_s",  # plant_node: the batched twin/monitor stream for viewers
    "rt_priority",  # plant_node, controller_node: SCHED_FIFO in real time
})
