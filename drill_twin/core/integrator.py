"""The one integrator step of the twin: stochastic Heun over one control period.

State vector ``x`` (length 2n + 3): ``[phi_0..phi_{n-1}, w_0..w_{n-1}, H, z, lp]`` with
phi [rad], w [rad/s] (node 0 = top drive, node n-1 = bit), H the coupled-process state,
and the controller's integral ``z`` [rad] and ZTorque low-pass ``lp`` [N m] (these stay
constant under a held torque).

:meth:`Plant.advance` advances ``len(dW)`` steps of size ``dt`` under either a held
torque (zero-order hold; the ROS plant and the sampled simulation) or a continuous
controller law (the paper's ideal drive). Stochastic Heun ("modified Euler"): the same
dW in predictor and corrector; the noise multiplies only the bit speed, which carries no
noise itself, so Ito and Stratonovich coincide. Deterministic runs pass dW = zeros and
``stochastic=None``, which is the ordinary Heun (RK2) scheme.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from ..config import BitRockParams, StochasticParams
from ..errors import BlowUpError
from .string import StringModel

__all__ = ["Plant", "ContinuousLaw"]

# law(w_top, t_hat, z, lp) -> (torque, dz, dlp)
ContinuousLaw = Callable[[float, float, float, float], tuple[float, float, float]]


class Plant:
    """Right-hand side and Heun step of the torsional model with the CP bit-rock law."""

    def __init__(self, model: StringModel, bitrock: BitRockParams, stochastic: StochasticParams | None,
                 dt: float) -> None:
        self.model = model
        self.bitrock = bitrock
        self.stochastic = stochastic
        self.dt = float(dt)
        n = model.n
        self.n = n
        self.size = 2 * n + 3
        self.i_top_w = n
        self.i_bit_w = 2 * n - 1
        self.i_h = 2 * n
        self.i_z = 2 * n + 1
        self.i_lp = 2 * n + 2
        self._A = np.ascontiguousarray(model.A)
        self._inv_top = 1.0 / model.inertia[0]
        self._inv_bit = 1.0 / model.inertia[-1]
        self._top_inertia = float(model.inertia[0])
        self._r = model.bit_radius_m
        self._n2 = 2 * n
        self._bitrock = (bitrock.a0, bitrock.a1, bitrock.a2, bitrock.a3)
        self._stoch = None if stochastic is None else (stochastic.a0m, stochastic.h, stochastic.nu1)

    # ------------------------------------------------------------------ physics
    def a0_effective(self, H: float) -> float:
        """a0 of Eq. 5, or A0 = a0m (h + H)^2 when stochastic."""
        sp = self.stochastic
        return self.bitrock.a0 if sp is None else sp.a0m * (sp.h + H) ** 2

    def bit_torque(self, x: NDArray[np.float64], wob_n: float) -> float:
        """Torque on bit [N m] at state x."""
        p = self.bitrock
        w = float(x[self.i_bit_w])
        return wob_n * self._r * self.a0_effective(float(x[self.i_h])) * (
            math.tanh(p.a1 * w) + p.a2 * w / (1.0 + p.a3 * w * w))

    def top_string_torque(self, x: NDArray[np.float64]) -> float:
        """Torque the string exerts back on the top drive, (K phi + C w)[0] [N m]."""
        n = self.n
        return float(-self._top_inertia * (self._A[n] @ x[: 2 * n]))

    def _eval(self, x: NDArray[np.float64], wob_n: float, torque: float | None, law: ContinuousLaw | None,
              out: NDArray[np.float64]) -> None:
        """dx/dt (drift part) into ``out``; A x is computed once and reused for T^."""
        n2, it, ib = self._n2, self.i_top_w, self.i_bit_w
        np.dot(self._A, x[:n2], out=out[:n2])
        if law is not None:
            torque, out[self.i_z], out[self.i_lp] = law(x.item(it), -self._top_inertia * out.item(it),
                                                        x.item(self.i_z), x.item(self.i_lp))
        out[it] += torque * self._inv_top
        w = x.item(ib)
        a0, a1, a2, a3 = self._bitrock
        if self._stoch is not None:
            a0m, h, nu1 = self._stoch
            H = x.item(self.i_h)
            a0 = a0m * (h + H) ** 2
            out[self.i_h] = -nu1 * w * w * H
        out[ib] -= wob_n * self._r * a0 * (math.tanh(a1 * w) + a2 * w / (1.0 + a3 * w * w)) * self._inv_bit

    # ------------------------------------------------------------------ the step
    def advance(self, x: NDArray[np.float64], wob_n: float, dW: NDArray[np.float64],
                torque: float | None = None, law: ContinuousLaw | None = None) -> NDArray[np.float64]:
        """Advance ``len(dW)`` Heun steps from ``x``; return the new state (x is not modified).

        Exactly one of ``torque`` (held [N m]) and ``law`` (continuous controller) is given.
        ``dW`` holds the Wiener increments (N(0, dt)); zeros for a deterministic run.
        Raises :class:`BlowUpError` when the state stops being finite.
        """
        dt = self.dt
        hdt = 0.5 * dt
        x = np.array(x, dtype=float)
        k1 = np.zeros(self.size)
        k2 = np.zeros(self.size)
        xp = np.empty(self.size)
        nu2 = self.stochastic.nu2 if self.stochastic is not None else 0.0
        with np.errstate(over="ignore", invalid="ignore"):  # a blow-up is reported below, not warned
            self._loop(x, k1, k2, xp, wob_n, dW, torque, law, nu2, dt, hdt)
        if not np.isfinite(x).all():
            raise BlowUpError("the state became non-finite (numerical blow-up): reduce dt_s or check the parameters")
        return x

    def _loop(self, x, k1, k2, xp, wob_n, dW, torque, law, nu2, dt, hdt) -> None:  # noqa: ANN001
        """The Heun substeps, in place on x (k1, k2, xp are scratch)."""
        ib, ih = self.i_bit_w, self.i_h
        ev = self._eval
        for dw in dW.tolist():
            ev(x, wob_n, torque, law, k1)
            g1 = nu2 * x.item(ib)
            np.multiply(k1, dt, out=xp)
            xp += x
            xp[ih] += g1 * dw
            ev(xp, wob_n, torque, law, k2)
            k1 += k2
            k1 *= hdt
            x += k1
            x[ih] += 0.5 * (g1 + nu2 * xp.item(ib)) * dw

    def rhs(self, x: NDArray[np.float64], wob_n: float, torque: float | None = None,
            law: ContinuousLaw | None = None) -> NDArray[np.float64]:
        """Deterministic right-hand side dx/dt (for scipy's solve_ivp references)."""
        out = np.zeros(self.size)
        self._eval(np.asarray(x, dtype=float), wob_n, torque, law, out)
        return out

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
        x[n : 2 * n] = omega
        probe = x.copy()
        tb = self.bit_torque(probe, wob_n)
        drag = m.alpha * m.inertia * omega  # C w = alpha M w (K 1 = 0)
        # torque through spring e (between e-1 and e) = tb + drag of nodes e..n-1
        spring_torque = tb + np.cumsum(drag[::-1])[::-1][1:]
        twist = spring_torque / m.stiffness
        phi = np.concatenate([[0.0], -np.cumsum(twist)])
        x[:n] = phi
        drive = tb + drag.sum()
        x[self.i_z] = drive / ki if ki > 0 else 0.0
        return x
