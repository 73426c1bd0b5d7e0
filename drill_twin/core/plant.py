"""The stateful twin: what ``plant_node`` wraps and the sampled simulation drives.

:class:`SteppedTwin` owns the state vector, the random stream and the operating inputs
(WOB) and advances exactly one control period per :meth:`step` with a held top torque, or per
:meth:`step_speed` with node 0 moved to a speed reference (the top drive in speed mode).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..config import TwinConfig
from ..errors import BlowUpError
from .bitrock import burn_in_h
from .integrator import StringDynamics
from .normals import NormalStream
from .step import speed_bound, substeps
from .string import build_model

__all__ = ["SteppedTwin", "make_dynamics", "substeps_per_period"]


def make_dynamics(cfg: TwinConfig) -> StringDynamics:
    """The :class:`StringDynamics` of ``cfg`` (its string, law, noise, step and continuous PI)."""
    return StringDynamics(build_model(cfg.string), cfg.bitrock, cfg.stochastic, cfg.dt_s, cfg.controller, cfg.omega_set)


substeps_per_period = substeps


class SteppedTwin:
    """One drill string, advanced one control period at a time.

    ``x0`` is the initial state (default: at rest). When stochastic, H starts from a
    15 s burn-in at the set speed (one draw from the seeded stream), unless ``x0``
    already carries a non-zero H or ``burn_in=False``.
    """

    def __init__(self, cfg: TwinConfig, period_s: float, x0: NDArray[np.float64] | None = None,
                 rng: NormalStream | np.random.Generator | None = None, burn_in: bool = True) -> None:
        self.cfg = cfg
        self.dynamics = make_dynamics(cfg)
        self.n_sub = substeps_per_period(period_s, cfg.dt_s)
        self.period_s = self.n_sub * cfg.dt_s
        self.rng = rng if rng is not None else NormalStream(cfg.seed)
        self.x = self.dynamics.rest_state() if x0 is None else np.array(x0, dtype=float)
        self.wob_n = cfg.wob_n
        self.t = 0.0
        self.steps = 0
        self.torque_nm = 0.0
        # speed mode (:meth:`step_speed`): the reference node 0 reached at the end of the last period
        self.speed_ref = float(self.x[self.dynamics.i_top_w])
        sp = cfg.stochastic
        if sp is not None and burn_in and self.x[self.dynamics.i_h] == 0.0:
            self.x[self.dynamics.i_h] = burn_in_h(self.rng, cfg.omega_set, sp)
        self._sqdt = math.sqrt(cfg.dt_s)

    def draw(self) -> NDArray[np.float64]:
        """Wiener increments for one period (zeros when deterministic)."""
        if self.cfg.stochastic is None:
            return np.zeros(self.n_sub)
        return self._sqdt * self.rng.standard_normal(self.n_sub)

    def step(self, torque_nm: float) -> None:
        """Advance one control period holding ``torque_nm`` [N m] at the top.

        Raises :class:`~drill_twin.errors.BlowUpError` (the state is left as it was) when the
        state stops being finite or a node speed exceeds 100x the set speed.
        """
        self.torque_nm = float(torque_nm)
        try:
            self.x = self.dynamics.advance(self.x, self.wob_n, self.draw(), self.torque_nm,
                                        w_bound=speed_bound(self.cfg.omega_set))
        except BlowUpError as err:
            raise BlowUpError(f"{err} (step {self.steps}, t = {self.t:.3f} s)") from None
        self.steps += 1
        self.t = self.steps * self.period_s

    def step_speed(self, ref_rad_s: float) -> None:
        """Advance one control period with node 0 on a prescribed motion to the speed reference ``ref_rad_s``.

        The reference is reached at the end of the period: node 0's acceleration over it is held at
        ``(ref - previous ref) / period`` (the previous reference is where node 0 is, up to rounding;
        at the start node 0's speed), the convention of :func:`~drill_twin.core.replay.replay_lanes`
        (a speed series r_0, r_1, ... is the replay grid [w_top(0), r_0, r_1, ...]), run by the same
        compiled step (:data:`~drill_twin.core.step.PRESCRIBED`). ``torque_nm`` becomes the drive torque
        that motion takes at the end of the period (the step's record). Raises
        :class:`~drill_twin.errors.BlowUpError` (the state is left as it was) as :meth:`step` does.
        """
        ref = float(ref_rad_s)
        acc = (ref - self.speed_ref) / self.period_s
        try:
            self.x, torque = self.dynamics.advance_prescribed(self.x, self.wob_n, self.draw(), acc,
                                                           w_bound=speed_bound(self.cfg.omega_set))
        except BlowUpError as err:
            raise BlowUpError(f"{err} (step {self.steps}, t = {self.t:.3f} s)") from None
        self.speed_ref = ref
        self.torque_nm = torque
        self.steps += 1
        self.t = self.steps * self.period_s

    # --- measurements (SI)
    @property
    def top_speed(self) -> float:
        return float(self.x[self.dynamics.i_top_w])

    @property
    def bit_speed(self) -> float:
        return float(self.x[self.dynamics.i_bit_w])

    @property
    def tob(self) -> float:
        """Torque on bit [N m]."""
        return self.dynamics.bit_torque(self.x, self.wob_n)

    @property
    def H(self) -> float:
        return float(self.x[self.dynamics.i_h])
