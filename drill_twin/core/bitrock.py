"""Bit-rock laws (Eq. 5 and two static-friction families) and the coupled process (Eq. 14-18).

Every law is written once here, as compiled vector code (:func:`vlaw`, on :mod:`.simd` lanes)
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
from .jit import njit
from numpy.typing import ArrayLike, NDArray

from ..config import LAWS, BitRockParams, StochasticParams
from .simd import LANES, exp2i, fma, select_ge0, splat, vabs, vfloor, vload, vmax, vmin, vstore

__all__ = [
    "LAWS",
    "LAW_ID",
    "LAW_COEFFS",
    "LAW_BOUNDS",
    "law_vector",
    "vlaw",
    "vtanh",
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
# Written on LANES-wide vectors (:mod:`.simd`): the step evaluates them for LANES realizations at
# once, R = 1 runs in lane 0 of the same code, and :func:`bit_torque` pads arrays into the same
# vectors, so every path gets the same bits.
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e+00


@njit(cache=True, inline="always", error_model="numpy")
def expm1_parts(x):
    """(s, p) with expm1(x) = s p + (s - 1) and s = 2^n, for x in [-40, 0].

    Cody-Waite reduction by ln 2 (n = round(x / ln 2)), then the Taylor series of expm1 to
    degree 14 on |r| <= ln2/2 in Horner form with fused multiply-adds; no libm call.
    """
    nn = vfloor(fma(x, _INV_LN2, 0.5))
    q = fma(nn, -_LN2_LO, fma(nn, -_LN2_HI, x))
    p = fma(q, 1 / 87178291200, 1 / 6227020800)
    p = fma(q, p, 1 / 479001600)
    p = fma(q, p, 1 / 39916800)
    p = fma(q, p, 1 / 3628800)
    p = fma(q, p, 1 / 362880)
    p = fma(q, p, 1 / 40320)
    p = fma(q, p, 1 / 5040)
    p = fma(q, p, 1 / 720)
    p = fma(q, p, 1 / 120)
    p = fma(q, p, 1 / 24)
    p = fma(q, p, 1 / 6)
    p = fma(q, p, 0.5)
    p = fma(q, p, 1.0)
    return exp2i(nn), p * q


@njit(cache=True, inline="always", error_model="numpy")
def vtanh(y):
    """tanh(y) lane by lane: tanh|y| = -m / (2 + m) with m = expm1(-2|y|).

    Within 3 ulp of ``math.tanh`` over the whole line (``test_step.py`` checks it);
    saturates to +-1 for |y| >= 20 exactly as the libm tanh does in double precision.
    """
    s, p = expm1_parts(-2.0 * vmin(vabs(y), 20.0))
    m = fma(s, p, s - 1.0)
    t = -m / (2.0 + m)
    return select_ge0(y, t, -t)


@njit(cache=True, inline="always", error_model="numpy")
def vexp_neg(x):
    """exp(x) for x <= 0 lane by lane (x below -40 is taken as -40: exp(-40) = 4e-18)."""
    s, p = expm1_parts(vmax(x, -40.0))
    return fma(s, p, s)


@njit(cache=True, inline="always", error_model="numpy")
def vlaw(law, c, w, hH, stochastic, a0m):
    """THE bit-rock law: Tb / (Wob R) [m] at bit speed ``w`` [rad/s] (vectors), magnitude included.

    ``c`` is the tuple of the packed coefficients (:func:`law_vector`), ``hH`` = h + H (used when
    ``stochastic``: the magnitude is a0m (h+H)^2 for Eq. 5, (h+H)^2 for the others).
    """
    c0, c1, c2, c3, c4 = c
    if law == EQ5:
        t = vtanh(c1 * w)
        shape = t + c2 * w / fma(c3 * w, w, 1.0)
        return a0m * (hH * hH) * shape if stochastic else c0 * shape
    aw = vabs(w)
    if law == STRIBECK:
        t = vtanh(c4 * w)
        shape = fma(fma(splat(c0 - c1), vexp_neg(-aw * c2), c1), t, c3 * w)
    else:
        t = vtanh(c3 * w)
        shape = vmax(fma(-c1, aw, c0), c2) * t
    return hH * hH * shape if stochastic else shape


@njit(cache=True, error_model="numpy")
def tanh_array(y):
    """:func:`vtanh` on a 1-D float64 array."""
    R = y.size
    out = np.empty(R)
    buf = np.zeros(LANES)
    for b0 in range(0, R, LANES):
        nb = min(LANES, R - b0)
        for r in range(nb):
            buf[r] = y[b0 + r]
        vstore(buf, 0, vtanh(vload(buf, 0)))
        for r in range(nb):
            out[b0 + r] = buf[r]
    return out


@njit(cache=True, error_model="numpy")
def _torque_array(law, c, wr, w, stochastic, a0m, hH):
    """Tb [N m] for arrays w and hH (= h + H): wr * :func:`vlaw`, as the step computes it."""
    R = w.size
    ct = (c[0], c[1], c[2], c[3], c[4])
    out = np.empty(R)
    wb = np.zeros(LANES)
    hb = np.ones(LANES)
    for b0 in range(0, R, LANES):
        nb = min(LANES, R - b0)
        for r in range(nb):
            wb[r] = w[b0 + r]
            hb[r] = hH[b0 + r]
        vstore(wb, 0, wr * vlaw(law, ct, vload(wb, 0), vload(hb, 0), stochastic, a0m))
        for r in range(nb):
            out[b0 + r] = wb[r]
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
