"""Bit-rock laws (Eq. 5 and two static-friction families) and the coupled process (Eq. 14-18).

Every law is written once here, as compiled scalar code (:func:`law_shape`, :func:`law_magnitude`)
that the one integrator step (:mod:`.step`) inlines for R = 1 (the ROS plant, ``simulate``) and
for R realizations (the Monte Carlo). :func:`bit_torque` evaluates the very same code on numpy
arrays (calibration fits, plots, reports).

Laws (``bitrock_law``), Tb [N m] at bit speed w [rad/s], Wob [N], bit radius R [m]:

- ``eq5`` (the paper's, default): ``Tb = Wob R a0 (tanh(a1 w) + a2 w / (1 + a3 w^2))``.
- ``stribeck`` (exponential Stribeck decay with static friction at rest):
  ``Tb = Wob R [(mu_c + (mu_s - mu_c) exp(-|w| / v_s)) tanh(w / eps) + c_v w]``.
- ``linear`` (linear velocity weakening): ``Tb = Wob R max(mu_s - gamma |w|, mu_min) tanh(w / eps)``.

``tanh(w / eps)`` regularises sgn(w) at rest (``sign_eps_rad_s``); its slope at rest,
``Wob R mu_s / eps``, must stay within the explicit step's reach (see :func:`rest_stiffness`).

Stochastic bit-rock (the coupled process): for ``eq5`` the paper's A0(t) = a0m (h + H)^2 replaces
a0; the other laws are multiplied by (h + H)^2 (mean 1), so a0m does not enter them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from ..config import LAWS, BitRockParams, StochasticParams

__all__ = [
    "LAWS",
    "LAW_ID",
    "LAW_COEFFS",
    "LAW_BOUNDS",
    "law_vector",
    "law_shape",
    "law_magnitude",
    "tanh_scale",
    "tanh_into",
    "tanh_array",
    "bit_torque",
    "friction_shape",
    "rest_stiffness",
    "ou_exact_step",
    "burn_in_h",
]

LAW_ID = {name: i for i, name in enumerate(LAWS)}
EQ5, STRIBECK, LINEAR = (LAW_ID[k] for k in ("eq5", "stribeck", "linear"))

# The BitRockParams fields each law uses (its fit parameters), and default search boxes.
LAW_COEFFS: dict[str, tuple[str, ...]] = {
    "eq5": ("a0", "a1", "a2", "a3"),
    "stribeck": ("mu_s", "mu_c", "v_s_rad_s", "viscous_s_rad"),
    "linear": ("mu_s", "gamma_s_rad", "mu_min"),
}
LAW_BOUNDS: dict[str, tuple[tuple[float, float], ...]] = {
    "eq5": ((0.0, 10.0), (0.0, 5.0), (0.0, 15.0), (0.0, 10.0)),  # Sec. 3, Eq. 19
    "stribeck": ((0.0, 5.0), (0.0, 5.0), (1e-3, 100.0), (0.0, 1.0)),
    "linear": ((0.0, 5.0), (0.0, 1.0), (0.0, 5.0)),
}
N_LAW = 5  # packed law coefficients


def law_vector(p: BitRockParams) -> tuple[int, NDArray[np.float64]]:
    """(law id, packed coefficients) of ``p``, in the order :func:`law_shape` reads them."""
    law = LAW_ID[p.law]
    c = np.zeros(N_LAW)
    if law == EQ5:
        c[:4] = p.a0, p.a1, p.a2, p.a3
    elif law == STRIBECK:
        c[:5] = p.mu_s, p.mu_c, 1.0 / p.v_s_rad_s, p.viscous_s_rad, 1.0 / p.sign_eps_rad_s
    else:
        c[:4] = p.mu_s, p.gamma_s_rad, p.mu_min, 1.0 / p.sign_eps_rad_s
    return law, c


# --------------------------------------------------------------------------- the laws, compiled
@njit(cache=True, inline="always", error_model="numpy")
def tanh_scale(law, c):
    """k in the law's tanh(k w): a1 for Eq. 5, 1/eps for the sign regularisation."""
    return c[1] if law == EQ5 else c[4] if law == STRIBECK else c[3]


@njit(cache=True, inline="always", error_model="numpy")
def law_shape(law, c, w, t):
    """Tb / (Wob R m) at bit speed ``w`` [rad/s], given ``t = tanh(tanh_scale * w)``."""
    if law == EQ5:
        return t + c[2] * w / (1.0 + c[3] * w * w)
    aw = abs(w)
    if law == STRIBECK:
        return (c[1] + (c[0] - c[1]) * math.exp(-aw * c[2])) * t + c[3] * w
    return max(c[0] - c[1] * aw, c[2]) * t


@njit(cache=True, inline="always", error_model="numpy")
def law_magnitude(law, c, stochastic, a0m, hH):
    """The law's multiplier m: a0 (Eq. 5), 1 (others); stochastic: a0m (h+H)^2, resp. (h+H)^2."""
    if stochastic:
        return a0m * (hH * hH) if law == EQ5 else hH * hH
    return c[0] if law == EQ5 else 1.0


# --------------------------------------------------------------------------- tanh
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e+00


@njit(cache=True, inline="always", error_model="numpy")
def tanh_into(y, out, bits):
    """out = tanh(y) elementwise, written so that LLVM vectorises it (no libm call).

    tanh|y| = -m / (2 + m) with m = expm1(-2|y|): Cody-Waite reduction by ln 2, the
    Taylor series of expm1 to degree 14 on |r| <= ln2/2, and 2^n built from its bits.
    Within 3 ulp of ``math.tanh`` over the whole line (``test_step.py`` checks it);
    saturates to +-1 for |y| >= 20 exactly as the libm tanh does in double precision.
    """
    R = y.size
    scale = bits.view(np.float64)
    for r in range(R):
        x = -2.0 * min(abs(y[r]), 20.0)
        n = math.floor(x * _INV_LN2 + 0.5)
        q = (x - n * _LN2_HI) - n * _LN2_LO
        out[r] = q * (1.0 + q * (1 / 2 + q * (1 / 6 + q * (1 / 24 + q * (1 / 120 + q * (1 / 720 + q * (
            1 / 5040 + q * (1 / 40320 + q * (1 / 362880 + q * (1 / 3628800 + q * (1 / 39916800 + q * (
                1 / 479001600 + q * (1 / 6227020800 + q * (1 / 87178291200))))))))))))))
        bits[r] = (np.int64(n) + 1023) << 52
    for r in range(R):
        sc = scale[r]
        m = sc * out[r] + (sc - 1.0)
        t = -m / (2.0 + m)
        out[r] = t if y[r] >= 0 else -t


@njit(cache=True, error_model="numpy")
def tanh_array(y):
    """:func:`tanh_into` on a 1-D array."""
    out = np.empty_like(y)
    bits = np.empty(y.size, dtype=np.int64)
    tanh_into(y, out, bits)
    return out


@njit(cache=True, error_model="numpy")
def _torque_array(law, c, wr, w, stochastic, a0m, hH):
    """Tb [N m] for arrays w and hH (= h + H), with the kernel's operations and order."""
    R = w.size
    k = tanh_scale(law, c)
    y = np.empty(R)
    t = np.empty(R)
    bits = np.empty(R, dtype=np.int64)
    for r in range(R):
        y[r] = k * w[r]
    tanh_into(y, t, bits)
    out = np.empty(R)
    for r in range(R):
        out[r] = wr * law_magnitude(law, c, stochastic, a0m, hH[r]) * law_shape(law, c, w[r], t[r])
    return out


def bit_torque(w: ArrayLike, wob_n: float, r_bit_m: float, p: BitRockParams,
               H: ArrayLike | None = None, stochastic: StochasticParams | None = None) -> float | NDArray[np.float64]:
    """Torque on bit Tb [N m] at bit speed ``w`` [rad/s] (scalar or array), the law of ``p``.

    With ``stochastic`` (and the coupled-process state ``H``, default 0), the law's
    magnitude follows the coupled process as in the integrator step.
    """
    law, c = law_vector(p)
    wa = np.asarray(w, dtype=float)
    flat = np.ascontiguousarray(wa.reshape(-1))
    if stochastic is None:
        hH = np.ones(flat.size)
        out = _torque_array(law, c, wob_n * r_bit_m, flat, False, 0.0, hH)
    else:
        Ha = np.broadcast_to(np.asarray(0.0 if H is None else H, dtype=float), wa.shape).reshape(-1)
        out = _torque_array(law, c, wob_n * r_bit_m, flat, True, stochastic.a0m, stochastic.h + Ha)
    return float(out[0]) if wa.ndim == 0 else out.reshape(wa.shape)


def friction_shape(w: ArrayLike, p: BitRockParams) -> float | NDArray[np.float64]:
    """The law at unit magnitude [-]: Tb / (Wob R a0) for Eq. 5, Tb / (Wob R) for the others."""
    law, c = law_vector(p)
    if law == EQ5:
        c[0] = 1.0
    wa = np.asarray(w, dtype=float)
    out = _torque_array(law, c, 1.0, np.ascontiguousarray(wa.reshape(-1)), False, 0.0, np.ones(wa.size))
    return float(out[0]) if wa.ndim == 0 else out.reshape(wa.shape)


def rest_stiffness(p: BitRockParams, wob_n: float, r_bit_m: float) -> float:
    """dTb/dw at rest [N m s/rad] (the stiffest point of the law for the explicit step)."""
    h = 1e-7
    return float((bit_torque(h, wob_n, r_bit_m, p) - bit_torque(-h, wob_n, r_bit_m, p)) / (2 * h))


# --------------------------------------------------------------------------- coupled process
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
