"""Bit-rock interaction (Eq. 5) and the coupled stochastic process (Eq. 14-18)."""

from __future__ import annotations

import math

import numpy as np

from ..config import BitRockParams, StochasticParams

__all__ = ["bit_torque", "friction_shape", "ou_exact_step", "burn_in_h"]


def friction_shape(w: float | np.ndarray, p: BitRockParams) -> float | np.ndarray:
    """tanh(a1 w) + a2 w / (1 + a3 w^2) [-], w the bit speed [rad/s]."""
    return np.tanh(p.a1 * w) + p.a2 * w / (1.0 + p.a3 * w * w)


def bit_torque(w: float | np.ndarray, wob_n: float, r_bit_m: float, p: BitRockParams,
               a0: float | np.ndarray | None = None) -> float | np.ndarray:
    """Torque on bit Tb = Wob R a0 (tanh(a1 w) + a2 w/(1 + a3 w^2)) [N m] (Eq. 5)."""
    return wob_n * r_bit_m * (p.a0 if a0 is None else a0) * friction_shape(w, p)


def ou_exact_step(H: float | np.ndarray, w: float, dt: float, sp: StochasticParams,
                  xi: float | np.ndarray) -> float | np.ndarray:
    """Exact transition of dH = -nu1 w^2 H dt + nu2 w dW over dt at frozen bit speed w."""
    decay = math.exp(-sp.nu1 * w * w * dt)
    return H * decay + math.sqrt(sp.variance * (1.0 - decay * decay)) * xi


def burn_in_h(rng: np.random.Generator, omega: float, sp: StochasticParams, duration_s: float = 15.0) -> float:
    """H after running the CP alone for ``duration_s`` at the nominal speed from H = 0.

    The paper integrates H alone for 15 s before plugging it in; its exact transition
    from 0 is one Gaussian draw (consumes one number from ``rng``).
    """
    return float(ou_exact_step(0.0, omega, duration_s, sp, rng.standard_normal()))
