"""Offline simulation of the twin: continuous (the paper's) or sampled control.

Both paths call :meth:`Plant.advance`, the same step the ROS plant uses. The sampled path
*is* the ROS loop without DDS: :class:`TwinPlant` plus :meth:`PIController.update`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..config import TwinConfig
from .controllers import PIController
from .plant import TwinPlant, make_plant, substeps_per_period
from .severity import severity

__all__ = ["SimResult", "simulate", "make_controller", "Start"]

Start = Literal["spinup", "equilibrium", "deterministic"]


@dataclass(frozen=True)
class SimResult:
    """Sampled trajectories (SI) and the final full state.

    ``t`` [s], ``w_bit``/``w_top`` [rad/s], ``torque_top``/``tob`` [N m], ``H`` [-].
    """

    t: NDArray[np.float64]
    w_bit: NDArray[np.float64]
    w_top: NDArray[np.float64]
    torque_top: NDArray[np.float64]
    tob: NDArray[np.float64]
    H: NDArray[np.float64]
    x_final: NDArray[np.float64]
    omega_set: float
    window_s: float

    @property
    def severity(self) -> float:
        """SSS over the last ``window_s`` seconds (Eq. 33)."""
        return severity(self.t, self.w_bit, self.omega_set, self.window_s)

    def summary(self) -> dict[str, float]:
        m = self.t >= self.t[-1] - self.window_s - 1e-9
        wb = self.w_bit[m]
        return {
            "severity": self.severity,
            "bit_speed_max_rad_s": float(wb.max()),
            "bit_speed_min_rad_s": float(wb.min()),
            "bit_speed_mean_rad_s": float(wb.mean()),
            "bit_speed_std_rad_s": float(wb.std()),
            "stick_fraction": float(np.mean(wb < 0.1)),
            "tob_mean_nm": float(self.tob[m].mean()),
        }


def make_controller(cfg: TwinConfig) -> PIController:
    return PIController(cfg.controller, cfg.omega_set, cfg.string.ir_kg_m2, cfg.string.pipe_impedance)


def simulate(cfg: TwinConfig, duration_s: float = 150.0, *, start: Start | None = None,
             x0: NDArray[np.float64] | None = None, seed: int | None = None, window_s: float = 60.0,
             record_period_s: float = 0.01) -> SimResult:
    """Simulate ``duration_s`` seconds.

    ``start``: ``spinup`` (string at rest, the top drive spins it up: the default when
    deterministic, and what reproduces the paper's stick-slip), ``equilibrium`` (on the
    pre-twisted steady rotation), or ``deterministic`` (the default when stochastic, as
    in the paper: a deterministic spin-up run of the same duration, whose end state is the
    stochastic run's start; H burned in alone for 15 s). ``x0`` overrides ``start``.
    ``seed`` overrides ``cfg.seed``. Samples are taken every control period when the
    controller is sampled, else every ``record_period_s``.
    """
    if start is None:
        start = "deterministic" if cfg.stochastic is not None else "spinup"
    plant = make_plant(cfg)
    if x0 is None:
        if start == "equilibrium":
            x0 = plant.equilibrium_state(cfg.omega_set, cfg.wob_n, cfg.controller.ki)
        elif start == "deterministic" and cfg.stochastic is not None:
            x0 = simulate(replace(cfg, stochastic=None), duration_s, start="spinup").x_final
        elif start in ("spinup", "deterministic"):
            x0 = plant.rest_state()
        else:
            raise ValueError(f"unknown start {start!r}")
    x0 = np.array(x0, dtype=float)
    rng = np.random.default_rng(cfg.seed if seed is None else seed)
    ctrl = make_controller(cfg)
    ctrl.reset(z=float(x0[plant.i_z]), lp=float(x0[plant.i_lp]))
    period = cfg.controller.control_period_s if cfg.controller.sampled else record_period_s
    twin = TwinPlant(cfg, period, x0=x0, rng=rng)
    n_steps = int(round(duration_s / twin.period_s))
    rec = np.empty((n_steps + 1, 6))

    def record(i: int, torque: float) -> None:
        rec[i] = (twin.t, twin.bit_speed, twin.top_speed, torque, twin.tob, twin.H)

    if cfg.controller.sampled:
        torque = 0.0
        for i in range(n_steps):
            torque = ctrl.update(twin.top_speed, twin.period_s)
            if i == 0:
                record(0, torque)
            twin.step(torque)
            record(i + 1, torque)
        twin.x[plant.i_z], twin.x[plant.i_lp] = ctrl.z, ctrl.lp
    else:
        law = ctrl.law
        p = twin.plant

        def drive_torque() -> float:
            x = twin.x
            return law(x[p.i_top_w], p.top_string_torque(x), x[p.i_z], x[p.i_lp])[0]

        record(0, drive_torque())
        for i in range(n_steps):
            twin.x = p.advance(twin.x, twin.wob_n, twin.draw(), law=law)
            twin.steps += 1
            twin.t = twin.steps * twin.period_s
            record(i + 1, drive_torque())
    return SimResult(t=rec[:, 0], w_bit=rec[:, 1], w_top=rec[:, 2], torque_top=rec[:, 3], tob=rec[:, 4],
                     H=rec[:, 5], x_final=twin.x.copy(), omega_set=cfg.omega_set, window_s=window_s)
