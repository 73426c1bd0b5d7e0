"""One drill string under the one step: :class:`StringDynamics`, a single-realization view of :mod:`.step`.

:meth:`StringDynamics.advance` runs ``len(dW)`` steps of the compiled stochastic Heun step under a held
top torque (zero-order hold: the ROS plant and the sampled simulation); :meth:`StringDynamics.rhs` is
the same compiled drift for scipy references. The state layout is
:class:`~drill_twin.core.state.StateLayout` (``plant.layout``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..config import BitRockParams, ControllerConfig, StochasticParams
from ..errors import BlowUpError
from .controllers import CtrlCoeffs, ctrl_coeffs
from .state import StateLayout
from .step import HELD, PRESCRIBED, REC_COLUMNS, advance, compile_model, drift
from .string import StringModel

__all__ = ["StringDynamics", "blowup_error", "check_step_stability"]


def check_step_stability(cfg) -> str | None:  # noqa: ANN001  (TwinConfig)
    """A warning text when the bit-rock law's slope at rest is too steep for the fixed step, else None.

    Near w = 0 the bit node alone obeys dw/dt = -(k_b / I_bit) w with k_b = dTb/dw at rest;
    explicit Heun is stable for dt k_b / I_bit < 2 (warned from 1.5 on). The static-friction
    laws' slope is Wob R mu_s / sign_eps_rad_s: raise ``sign_eps_rad_s`` or lower ``dt_s``.
    """
    from .bitrock import rest_stiffness
    from .string import build_model

    model = build_model(cfg.string)
    kb = rest_stiffness(cfg.bitrock, cfg.wob_n, model.bit_radius_m)
    ratio = cfg.dt_s * kb / float(model.inertia[-1])
    if ratio < 1.5:
        return None
    what = "UNSTABLE (a stuck bit chatters)" if ratio >= 2.0 else "close to the stability limit"
    fix = ("raise sign_eps_rad_s or lower dt_s" if cfg.bitrock.law != "eq5" else "lower dt_s")
    return (f"the bit-rock law's slope at rest ({kb:.4g} N m s/rad) is {what} for dt_s = {cfg.dt_s:g} s and the bit "
            f"inertia {float(model.inertia[-1]):.4g} kg m^2 (dt k_b / I_bit = {ratio:.2f}; stable below 2): {fix}")


def blowup_error(x: NDArray[np.float64], layout: StateLayout, w_bound: float, t_s: float | None = None) -> BlowUpError:
    """The error for a state the step flagged: non-finite, or a node speed beyond ``w_bound``."""
    at = "" if t_s is None else f" at t = {t_s:.3f} s"
    if not np.isfinite(x).all():
        return BlowUpError(f"numerical blow-up{at}: the state became non-finite; reduce dt_s, raise the control "
                           f"rate or check the parameters")
    w = float(np.max(np.abs(x[layout.w])))
    return BlowUpError(f"numerical blow-up{at}: a node speed reached {w:.4g} rad/s, beyond the physical bound "
                       f"{w_bound:.4g} rad/s (100x the set speed); reduce dt_s, raise the control rate or check "
                       f"the parameters and commands")


class StringDynamics:
    """Right-hand side and Heun step of the torsional model with its bit-rock law, one realization.

    ``controller`` (with ``omega_set`` [rad/s]) is only needed for :meth:`rhs` under the
    continuous PI law.
    """

    def __init__(self, model: StringModel, bitrock: BitRockParams, stochastic: StochasticParams | None,
                 dt: float, controller: ControllerConfig | None = None, omega_set: float = 0.0) -> None:
        self.model = model
        self.bitrock = bitrock
        self.stochastic = stochastic
        self.dt = float(dt)
        self.layout = StateLayout(model.n)
        self.n = model.n
        self.size = self.layout.size
        self._cm_cache: dict[int, object] = {}
        self.compiled = compile_model(model, bitrock, stochastic, dt, dt)
        self._cc: CtrlCoeffs | None = (None if controller is None
                                       else ctrl_coeffs(controller, omega_set, model.cfg.pipe_impedance))

    # layout shorthands
    @property
    def i_top_w(self) -> int:
        return self.layout.top_w

    @property
    def i_bit_w(self) -> int:
        return self.layout.bit_w

    @property
    def i_h(self) -> int:
        return self.layout.h

    @property
    def i_z(self) -> int:
        return self.layout.z

    @property
    def i_lp(self) -> int:
        return self.layout.lp

    # ------------------------------------------------------------------ physics
    def bit_torque(self, x: NDArray[np.float64], wob_n: float) -> float:
        """Torque on bit [N m] at state x (the law of the step)."""
        from .bitrock import bit_torque

        return float(bit_torque(float(x[self.layout.bit_w]), wob_n, self.model.bit_radius_m, self.bitrock,
                                H=float(x[self.layout.h]), stochastic=self.stochastic))

    # ------------------------------------------------------------------ the step
    def advance(self, x: NDArray[np.float64], wob_n: float, dW: NDArray[np.float64], torque: float,
                w_bound: float = math.inf) -> NDArray[np.float64]:
        """Advance ``len(dW)`` Heun steps from ``x`` holding ``torque`` [N m]; return the new state.

        ``dW`` holds the Wiener increments (N(0, dt)); zeros (or any, when deterministic) for
        a deterministic run. Raises :class:`BlowUpError` when the state stops being finite or
        a node speed exceeds ``w_bound`` [rad/s].
        """
        return self._advance_one(x, wob_n, dW, torque, HELD, w_bound)[0]

    def advance_prescribed(self, x: NDArray[np.float64], wob_n: float, dW: NDArray[np.float64], acc: float,
                           w_bound: float = math.inf) -> tuple[NDArray[np.float64], float]:
        """Advance ``len(dW)`` Heun steps from ``x`` with node 0 on the held acceleration ``acc`` [rad/s^2]
        (the step's :data:`~drill_twin.core.step.PRESCRIBED` mode, as the offline replay runs it).

        Returns (the new state, the drive torque the motion takes at its end [N m]: the step's
        record ``Ir (acc - (A x)_top)``). Raises :class:`BlowUpError` as :meth:`advance` does.
        """
        xs, rec = self._advance_one(x, wob_n, dW, acc, PRESCRIBED, w_bound, record=True)
        return xs, float(rec[1, REC_COLUMNS.index("torque_top"), 0])

    def _advance_one(self, x: NDArray[np.float64], wob_n: float, dW: NDArray[np.float64], held: float, mode: int,
                     w_bound: float, record: bool = False) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        """One lane of the step for ``len(dW)`` steps, ``held`` the torque (HELD) or node 0's
        acceleration (PRESCRIBED); the new state and, with ``record``, the step's record."""
        dW = np.asarray(dW, dtype=float)
        steps = dW.size
        cm = self._cm_cache.get(steps)
        if cm is None:
            cm = compile_model(self.model, self.bitrock, self.stochastic, self.dt, steps * self.dt)
            self._cm_cache[steps] = cm
        xs = np.array(x, dtype=float).reshape(-1, 1)
        ctrl = np.zeros((4, 1))
        ctrl[3, 0] = held
        blow = np.full(1, -1, dtype=np.int64)
        rec = np.zeros((2, len(REC_COLUMNS), 1)) if record else None
        normals = dW.reshape(1, -1) if self.stochastic is not None else None
        advance(cm, xs, wob_n, 1, mode=mode, ctrl=ctrl, normals=normals, sqdt=1.0, w_bound=w_bound, blow=blow, rec=rec)
        if blow[0] >= 0:
            raise blowup_error(xs[:, 0], self.layout, w_bound)
        return xs[:, 0], rec

    def rhs(self, x: NDArray[np.float64], wob_n: float, torque: float | None = None) -> NDArray[np.float64]:
        """Deterministic right-hand side dx/dt: held ``torque``, else the continuous PI (needs ``controller``)."""
        if torque is None and self._cc is None:
            raise ValueError("StringDynamics.rhs without a torque needs the StringDynamics built with a controller")
        return drift(self.compiled, x, wob_n, torque=torque, cc=self._cc)

    # ------------------------------------------------------------------ initial states
    def rest_state(self) -> NDArray[np.float64]:
        """String at rest, untwisted (the spin-up start)."""
        return np.zeros(self.size)

    def equilibrium_state(self, omega: float, wob_n: float, ki: float) -> NDArray[np.float64]:
        """Pre-twisted steady rotation at ``omega`` [rad/s]: every node at omega, springs
        carrying bit torque plus Rayleigh drag, the PI integral holding the drive torque.
        """
        m = self.model
        n = self.n
        x = np.zeros(self.size)
        x[self.layout.w] = omega
        tb = self.bit_torque(x, wob_n)
        drag = m.alpha * m.inertia * omega  # C w = alpha M w (K 1 = 0)
        # torque through spring e (between e-1 and e) = tb + drag of nodes e..n-1
        spring_torque = tb + np.cumsum(drag[::-1])[::-1][1:]
        twist = spring_torque / m.stiffness
        phi = np.concatenate([[0.0], -np.cumsum(twist)])
        x[:n] = phi
        drive = tb + drag.sum()
        x[self.layout.z] = drive / ki if ki > 0 else 0.0
        return x
