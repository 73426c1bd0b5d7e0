"""Offline simulation of the twin: continuous (the paper's) or sampled control.

Both run the one compiled step (:mod:`.step`) that the ROS plant uses, through the driver
:func:`~drill_twin.core.batch.run` with R = 1. The sampled path runs the same compiled
:func:`~drill_twin.core.controllers.pi_sample` that ``controller_node``'s
:meth:`PIController.update` runs, so it *is* the ROS loop without DDS.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal, Sequence

import numpy as np
from numpy.typing import NDArray

from ..config import TwinConfig
from .batch import run
from .controllers import PIController
from .integrator import blowup_error
from .normals import NormalStream, stream_for
from .plant import make_dynamics
from .severity import severity
from .step import speed_bound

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
             x0: NDArray[np.float64] | None = None, seed: int | Sequence[int] | None = None, window_s: float = 60.0,
             record_period_s: float = 0.01, rng: NormalStream | np.random.Generator | None = None,
             controller: str | None = None) -> SimResult:
    """Simulate ``duration_s`` seconds.

    ``start``: ``spinup`` (string at rest, the top drive spins it up: the default when
    deterministic, and what reproduces the paper's stick-slip), ``equilibrium`` (on the
    pre-twisted steady rotation), or ``deterministic`` (the default when stochastic, as
    in the paper: a deterministic spin-up run of the same duration, whose end state is the
    stochastic run's start; H burned in alone for 15 s). ``x0`` overrides ``start``.
    ``seed`` (or a ready ``rng``) overrides ``cfg.seed``. Samples are taken every control
    period when the controller is sampled, else every ``record_period_s``.

    ``controller``: a plug-in law ``plugin:PATH.py:make_law`` (:mod:`.plugin`) instead of
    ``cfg``'s PI, sampled at ``cfg``'s control period; the stochastic run's law starts from
    the deterministic run's end state, as a map point does. None or a built-in name: ``cfg``'s PI.

    Raises :class:`~drill_twin.errors.BlowUpError` when the state stops being finite or a
    node speed exceeds 100x the set speed.
    """
    from .plugin import law_for

    law = law_for(controller, cfg) if controller is not None else None
    if start is None:
        start = "deterministic" if cfg.stochastic is not None else "spinup"
    plant = make_dynamics(cfg)
    if x0 is None:
        if start == "equilibrium":
            x0 = plant.equilibrium_state(cfg.omega_set, cfg.wob_n, cfg.controller.ki)
        elif start == "deterministic" and cfg.stochastic is not None:
            if law is not None:  # the law's state after the deterministic run carries on, as in a map point
                x0 = run(replace(cfg, stochastic=None), duration_s, plant.rest_state(), None, window_s=window_s,
                         record_period_s=record_period_s, law=law).x[:, 0]
            else:
                x0 = simulate(replace(cfg, stochastic=None), duration_s, start="spinup",
                              record_period_s=record_period_s).x_final
        elif start in ("spinup", "deterministic"):
            x0 = plant.rest_state()
        else:
            raise ValueError(f"unknown start {start!r}")
    x0 = np.array(x0, dtype=float)
    if rng is None:
        rng = stream_for(cfg.seed if seed is None else seed)
    rngs = [rng] if cfg.stochastic is not None else None
    res = run(cfg, duration_s, x0, rngs, window_s=window_s, record_period_s=record_period_s, record=True, law=law)
    if res.blowup_index[0] >= 0:
        i = int(res.blowup_index[0])
        raise blowup_error(res.x[:, 0], res.compiled.layout, speed_bound(cfg.omega_set), t_s=i * res.period_s)
    rec = res.records[:, :, 0]
    t = np.arange(rec.shape[0]) * res.period_s
    return SimResult(t=t, w_bit=rec[:, 0].copy(), w_top=rec[:, 1].copy(), torque_top=rec[:, 2].copy(),
                     tob=rec[:, 3].copy(), H=rec[:, 4].copy(), x_final=res.x[:, 0].copy(), omega_set=cfg.omega_set,
                     window_s=window_s)
