"""BENCHMARK BASELINE ONLY: the Monte Carlo kernel as it was before the one-physics step (drill_twin 0.1, commit 1559a13).

Frozen so that benchmarks can report the present step's speed as a ratio against it, side by
side in one process. No production path imports this file.

Original docstring: Many realizations at once: :meth:`Plant.advance` compiled with numba, vectorised.

This module runs *the same integrator step* as :class:`~drill_twin.core.integrator.Plant`
(stochastic Heun, the same dW in predictor and corrector, noise only on H, the continuous
PI law of :meth:`PIController.law` or the sampled :meth:`PIController.update`), for ``R``
realizations side by side: the state is a ``(2n + 3, R)`` array with the realizations
contiguous, so every inner loop runs over realizations and vectorises.

Differences to the plain path are floating-point only:

- ``A x`` uses the nonzero band of the very same matrix ``Plant._A`` (K is a tridiagonal
  chain and C = alpha M + beta K, so each velocity row has six nonzeros); the dense
  ``A @ x`` adds the same products in BLAS order, so results agree to rounding
  (checked by ``test/test_batch.py``: severity to 1e-9 relative, deterministic and
  stochastic with the same draws).
- ``tanh`` is evaluated by a vectorisable expm1-based formula within 3 ulp of libm's
  (``_tanh_into``), and the controller law with selects instead of early returns (the
  same results: the branches pick the same values). Kernels use ``error_model="numpy"``
  (no Python ZeroDivisionError checks, which would stop vectorisation; no divisor here
  can be zero).
- The random numbers are drawn by NumPy, per realization, in exactly the order
  :class:`SteppedTwin` draws them (one ``standard_normal()`` for the H burn-in, then
  ``sqrt(dt) * standard_normal(n_sub)`` per chunk), and handed to the kernel.

Memory does not grow with simulated time: the kernel keeps the running max/min of the
bit speed over the chunk ends inside the severity window and never stores trajectories.
A realization whose state stops being finite is flagged with the record index at which
it was found (``blowup_index``), and its extrema are not to be used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
from numba import njit
from numpy.typing import NDArray

from drill_twin.config import TwinConfig
from drill_twin.core.bitrock import burn_in_h
from drill_twin.core.plant import substeps_per_period
from drill_twin.core.severity import severity_from_extrema
from drill_twin.core.string import build_model


class _OldPlant:  # the attributes the old kernel_setup read off the old Plant
    def __init__(self, cfg):
        m = build_model(cfg.string)
        self.n = m.n
        self._A = np.ascontiguousarray(m.A)
        self._r = m.bit_radius_m
        self._inv_top = 1.0 / m.inertia[0]
        self._inv_bit = 1.0 / m.inertia[-1]
        self._top_inertia = float(m.inertia[0])

    def rest_state(self):
        return np.zeros(2 * self.n + 3)


make_plant = _OldPlant

__all__ = [
    "BatchResult",
    "KernelSetup",
    "kernel_setup",
    "run_batch",
    "deterministic_run",
    "realization_rng",
    "window_start_index",
]

# indices into the packed parameter vector of the kernel
_P_OMEGA, _P_KP, _P_KI, _P_LIM, _P_MOB, _P_Z, _P_TAU, _P_ZT = range(8)
_P_A0, _P_A1, _P_A2, _P_A3, _P_A0M, _P_H, _P_NU1, _P_NU2, _P_STOCH = range(8, 17)
_P_DT, _P_WR, _P_INVTOP, _P_INVBIT, _P_IR, _P_PERIOD, _P_SAMPLED = range(17, 24)
_NP = 24


def realization_rng(seed: int, grid_index: int, realization: int) -> np.random.Generator:
    """The random stream of realization ``r`` at grid point ``g``: ``default_rng([seed, g, r])``.

    Independent of scheduling (worker count, cluster, resume), so every path gives the
    same answer for the same seed.
    """
    return np.random.default_rng([int(seed), int(grid_index), int(realization)])


def window_start_index(n_records: int, period_s: float, window_s: float) -> int:
    """First record index (0..n_records) inside the severity window.

    Records are taken at t_i = i * period_s (i = 0 is the initial state), and
    :func:`drill_twin.core.severity.severity` keeps t_i >= t_last - window_s - 1e-9.
    """
    t = np.arange(n_records + 1) * period_s
    return int(np.argmax(t >= t[-1] - window_s - 1e-9))


@dataclass(frozen=True)
class KernelSetup:
    """Everything the kernel needs for one configuration (one grid point)."""

    params: NDArray[np.float64]
    cphi: NDArray[np.float64]  # (n, 3) band of A for the twist part of the velocity rows
    cw: NDArray[np.float64]  # (n, 3) band of A for the speed part
    n: int
    n_sub: int
    period_s: float
    sampled: bool

    @property
    def size(self) -> int:
        return 2 * self.n + 3


def kernel_setup(cfg: TwinConfig, record_period_s: float = 0.01) -> KernelSetup:
    """Pack ``cfg`` for the kernel, chunked like :func:`~drill_twin.core.simulate.simulate`."""
    plant = make_plant(cfg)
    n = plant.n
    A = plant._A
    cphi = np.zeros((n, 3))
    cw = np.zeros((n, 3))
    band = np.zeros_like(A, dtype=bool)
    for i in range(n):
        band[i, n + i] = True
        for k, j in enumerate((i - 1, i, i + 1)):
            if 0 <= j < n:
                cphi[i, k] = A[n + i, j]
                cw[i, k] = A[n + i, n + j]
                band[n + i, j] = band[n + i, n + j] = True
    if np.any(A[~band] != 0.0) or np.any(np.diag(A[:n, n:]) != 1.0):
        raise ValueError("the system matrix is not a tridiagonal chain; the batch kernel cannot run it")
    c = cfg.controller
    sp = cfg.stochastic
    br = cfg.bitrock
    sampled = c.sampled
    period = c.control_period_s if sampled else record_period_s
    n_sub = substeps_per_period(period, cfg.dt_s)
    p = np.zeros(_NP)
    p[_P_OMEGA] = cfg.omega_set
    p[_P_KP], p[_P_KI], p[_P_LIM] = c.kp, c.ki, c.torque_limit_nm
    p[_P_MOB], p[_P_Z], p[_P_TAU] = c.mobility, cfg.string.pipe_impedance, c.hp_tau_s
    p[_P_ZT] = 1.0 if c.strategy == "ztorque" else 0.0
    p[_P_A0], p[_P_A1], p[_P_A2], p[_P_A3] = br.a0, br.a1, br.a2, br.a3
    if sp is not None:
        p[_P_A0M], p[_P_H], p[_P_NU1], p[_P_NU2], p[_P_STOCH] = sp.a0m, sp.h, sp.nu1, sp.nu2, 1.0
    p[_P_DT] = cfg.dt_s
    p[_P_WR] = cfg.wob_n * plant._r  # Plant evaluates wob_n * r first
    p[_P_INVTOP], p[_P_INVBIT], p[_P_IR] = plant._inv_top, plant._inv_bit, plant._top_inertia
    p[_P_PERIOD] = n_sub * cfg.dt_s
    p[_P_SAMPLED] = 1.0 if sampled else 0.0
    return KernelSetup(params=p, cphi=cphi, cw=cw, n=n, n_sub=n_sub, period_s=n_sub * cfg.dt_s, sampled=sampled)


# --------------------------------------------------------------------------- the kernel
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e+00


@njit(cache=True, inline="always", error_model="numpy")
def _tanh_into(y, out, bits):
    """out = tanh(y) elementwise, written so that LLVM vectorises it (no libm call).

    tanh|y| = -m / (2 + m) with m = expm1(-2|y|): Cody-Waite reduction by ln 2, the
    Taylor series of expm1 to degree 14 on |r| <= ln2/2, and 2^n built from its bits.
    Within 3 ulp of ``math.tanh`` over the whole line (``test_batch.py`` checks it);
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
    """:func:`_tanh_into` on a 1-D array (for tests)."""
    out = np.empty_like(y)
    bits = np.empty(y.size, dtype=np.int64)
    _tanh_into(y, out, bits)
    return out


@njit(cache=True, inline="always", error_model="numpy")
def _law(p, w_top, t_hat, z, lp):
    """PIController.law, the same operations in the same order."""
    e = p[_P_OMEGA] - w_top
    dlp = 0.0
    if p[_P_ZT] != 0.0:
        e -= p[_P_MOB] * (t_hat - lp) / p[_P_Z]
        dlp = (t_hat - lp) / p[_P_TAU]
    u = p[_P_KP] * e + p[_P_KI] * z
    lim = p[_P_LIM]
    if u > lim:
        return lim, (0.0 if e > 0 else e), dlp
    if u < -lim:
        return -lim, (0.0 if e < 0 else e), dlp
    return u, e, dlp


@njit(cache=True, inline="always", error_model="numpy")
def _eval(p, cphi, cw, x, held, out, n, R, yb, tb, bits):
    """Plant._eval for all realizations: drift dx/dt of x (S, R) into out (S, R)."""
    it = n
    ib = 2 * n - 1
    ih = 2 * n
    iz = 2 * n + 1
    ilp = 2 * n + 2
    # twist rows: (A x)[i] = x[n + i] exactly; the caller reads x[n + i] instead of out[i]
    # velocity rows: the six nonzeros of A's row, in column order
    for r in range(R):
        out[n, r] = (cphi[0, 1] * x[0, r] + cphi[0, 2] * x[1, r]
                     + cw[0, 1] * x[n, r] + cw[0, 2] * x[n + 1, r])
    for i in range(1, n - 1):
        a0, a1, a2 = cphi[i, 0], cphi[i, 1], cphi[i, 2]
        b0, b1, b2 = cw[i, 0], cw[i, 1], cw[i, 2]
        for r in range(R):
            out[n + i, r] = (a0 * x[i - 1, r] + a1 * x[i, r] + a2 * x[i + 1, r]
                             + b0 * x[n + i - 1, r] + b1 * x[n + i, r] + b2 * x[n + i + 1, r])
    m = n - 1
    for r in range(R):
        out[n + m, r] = (cphi[m, 0] * x[m - 1, r] + cphi[m, 1] * x[m, r]
                         + cw[m, 0] * x[n + m - 1, r] + cw[m, 1] * x[n + m, r])
    inv_top = p[_P_INVTOP]
    if p[_P_SAMPLED] != 0.0:
        for r in range(R):
            out[it, r] += held[r] * inv_top
            out[iz, r] = 0.0
            out[ilp, r] = 0.0
    else:  # PIController.law, written with selects so that the loop vectorises
        mir = -p[_P_IR]
        omega, kp, ki, lim = p[_P_OMEGA], p[_P_KP], p[_P_KI], p[_P_LIM]
        if p[_P_ZT] != 0.0:
            mob, zimp, tau = p[_P_MOB], p[_P_Z], p[_P_TAU]
            for r in range(R):
                t_hat = mir * out[it, r]
                lp = x[ilp, r]
                e = omega - x[it, r]
                e -= mob * (t_hat - lp) / zimp
                out[ilp, r] = (t_hat - lp) / tau
                u = kp * e + ki * x[iz, r]
                hi = u > lim
                lo = u < -lim
                out[iz, r] = (0.0 if e > 0 else e) if hi else ((0.0 if e < 0 else e) if lo else e)
                out[it, r] += (lim if hi else (-lim if lo else u)) * inv_top
        else:
            for r in range(R):
                e = omega - x[it, r]
                u = kp * e + ki * x[iz, r]
                hi = u > lim
                lo = u < -lim
                out[iz, r] = (0.0 if e > 0 else e) if hi else ((0.0 if e < 0 else e) if lo else e)
                out[ilp, r] = 0.0
                out[it, r] += (lim if hi else (-lim if lo else u)) * inv_top
    wr = p[_P_WR]
    inv_bit = p[_P_INVBIT]
    a1, a2, a3 = p[_P_A1], p[_P_A2], p[_P_A3]
    for r in range(R):
        yb[r] = a1 * x[ib, r]
    _tanh_into(yb, tb, bits)
    if p[_P_STOCH] != 0.0:
        a0m, h, mnu1 = p[_P_A0M], p[_P_H], -p[_P_NU1]
        for r in range(R):
            w = x[ib, r]
            H = x[ih, r]
            hh = h + H
            a0 = a0m * (hh * hh)
            out[ih, r] = mnu1 * w * w * H
            out[ib, r] -= wr * a0 * (tb[r] + a2 * w / (1.0 + a3 * w * w)) * inv_bit
    else:
        a0 = p[_P_A0]
        for r in range(R):
            w = x[ib, r]
            out[ih, r] = 0.0
            out[ib, r] -= wr * a0 * (tb[r] + a2 * w / (1.0 + a3 * w * w)) * inv_bit


BLOCK = 32  # realizations per cache block: 4 working arrays of (2n+3) x 32 doubles fit in L1


@njit(cache=True, error_model="numpy", nogil=True)
def _kernel(p, cphi, cw, x, z, sqdt, n_chunks, n_sub, rec0, i_win, ctrl, wmax, wmin, blow):
    """Run :func:`_kernel_block` on cache-sized blocks of realizations.

    ``z`` (R, >= n_chunks * n_sub) holds each realization's standard normals in draw
    order; the Wiener increments are ``sqdt * z`` (the product SteppedTwin.draw forms).
    """
    R = x.shape[1]
    steps = n_chunks * n_sub
    for b0 in range(0, R, BLOCK):
        b1 = min(R, b0 + BLOCK)
        nb = b1 - b0
        dW = np.empty((steps, nb))
        for r in range(nb):
            for k in range(steps):
                dW[k, r] = sqdt * z[b0 + r, k]
        xb = np.ascontiguousarray(x[:, b0:b1])
        cb = np.ascontiguousarray(ctrl[:, b0:b1])
        hi = np.ascontiguousarray(wmax[b0:b1])
        lo = np.ascontiguousarray(wmin[b0:b1])
        bl = np.ascontiguousarray(blow[b0:b1])
        _kernel_block(p, cphi, cw, xb, dW, n_chunks, n_sub, rec0, i_win, cb, hi, lo, bl)
        x[:, b0:b1] = xb
        ctrl[:, b0:b1] = cb
        wmax[b0:b1] = hi
        wmin[b0:b1] = lo
        blow[b0:b1] = bl


@njit(cache=True, error_model="numpy", nogil=True)
def _kernel_block(p, cphi, cw, x, dW, n_chunks, n_sub, rec0, i_win, ctrl, wmax, wmin, blow):
    """Advance ``n_chunks`` chunks of ``n_sub`` Heun steps for every realization.

    ``x`` (S, R) is advanced in place. ``dW`` (n_chunks * n_sub, R) holds the Wiener
    increments. ``rec0`` is the record index before the first chunk; a chunk end with
    record index >= ``i_win`` updates ``wmax``/``wmin``. ``ctrl`` (4, R) is the sampled
    controller's memory (prev_w, prev_torque, has_prev, held torque). ``blow`` (R,) is
    -1 while finite, else the record index at which the state was found non-finite.
    """
    S, R = x.shape
    n = (S - 3) // 2
    it = n
    ib = 2 * n - 1
    ih = 2 * n
    iz = 2 * n + 1
    ilp = 2 * n + 2
    dt = p[_P_DT]
    hdt = 0.5 * dt
    nu2 = p[_P_NU2]
    sampled = p[_P_SAMPLED] != 0.0
    zt = p[_P_ZT] != 0.0
    period = p[_P_PERIOD]
    ir = p[_P_IR]
    k1 = np.zeros((S, R))
    k2 = np.zeros((S, R))
    xp = np.empty((S, R))
    g1 = np.empty(R)
    yb = np.empty(R)
    tb = np.empty(R)
    bits = np.empty(R, dtype=np.int64)
    held = ctrl[3]
    for c in range(n_chunks):
        if sampled:  # PIController.update at the start of each control period
            for r in range(R):
                w_top = x[it, r]
                t_hat = 0.0
                if zt:
                    prev_t = ctrl[1, r]
                    if ctrl[2, r] == 0.0:
                        t_hat = prev_t
                        x[ilp, r] = t_hat
                    else:
                        t_hat = prev_t - ir * (w_top - ctrl[0, r]) / period
                torque, dz, dlp = _law(p, w_top, t_hat, x[iz, r], x[ilp, r])
                x[iz, r] += period * dz
                x[ilp, r] += period * dlp
                ctrl[0, r] = w_top
                ctrl[1, r] = torque
                ctrl[2, r] = 1.0
                held[r] = torque
        for s in range(n_sub):
            k = c * n_sub + s
            _eval(p, cphi, cw, x, held, k1, n, R, yb, tb, bits)
            for r in range(R):
                g1[r] = nu2 * x[ib, r]
            for i in range(n):  # twist rows: k1[i] = x[n + i]
                for r in range(R):
                    xp[i, r] = x[n + i, r] * dt + x[i, r]
            for i in range(n, S):
                for r in range(R):
                    xp[i, r] = k1[i, r] * dt + x[i, r]
            for r in range(R):
                xp[ih, r] += g1[r] * dW[k, r]
            _eval(p, cphi, cw, xp, held, k2, n, R, yb, tb, bits)
            for i in range(n):  # twist rows first (k1 = x[n + i], k2 = xp[n + i]), then the rest
                for r in range(R):
                    x[i, r] += (x[n + i, r] + xp[n + i, r]) * hdt
            for i in range(n, S):  # (sampled: dz = dlp = 0, so z and lp stay exactly)
                for r in range(R):
                    x[i, r] += (k1[i, r] + k2[i, r]) * hdt
            for r in range(R):
                x[ih, r] += 0.5 * (g1[r] + nu2 * xp[ib, r]) * dW[k, r]
        rec = rec0 + c + 1
        for r in range(R):
            if blow[r] < 0:
                ok = True
                for i in range(S):
                    if not math.isfinite(x[i, r]):
                        ok = False
                        break
                if not ok:
                    blow[r] = rec
        if rec >= i_win:
            for r in range(R):
                w = x[ib, r]
                if w > wmax[r]:
                    wmax[r] = w
                if w < wmin[r]:
                    wmin[r] = w


# --------------------------------------------------------------------------- drivers
@dataclass(frozen=True)
class BatchResult:
    """Outcome of R realizations at one operating point.

    ``severity`` (R,) is NaN where ``blowup_index`` >= 0 (record index at which the state
    was found non-finite; t = index * period_s). ``x_final`` (S, R) is the final state.
    """

    severity: NDArray[np.float64]
    w_max: NDArray[np.float64]
    w_min: NDArray[np.float64]
    blowup_index: NDArray[np.int64]
    x_final: NDArray[np.float64]
    period_s: float

    @property
    def blown_up(self) -> NDArray[np.int64]:
        """Indices of the realizations that blew up."""
        return np.flatnonzero(self.blowup_index >= 0)


def run_batch(cfg: TwinConfig, duration_s: float, x0: NDArray[np.float64],
              rngs: Sequence[np.random.Generator] | None, *, window_s: float = 60.0,
              record_period_s: float = 0.01, burn_in: bool = True, time_chunk_s: float = 10.0) -> BatchResult:
    """Run ``len(rngs)`` realizations (or one deterministic run when ``rngs`` is None).

    Equivalent, realization by realization, to ``simulate(cfg, duration_s, x0=x0, rng=..)``
    with ``rngs[r]`` as its stream: H is burned in from ``rngs[r]`` first (when
    stochastic, ``burn_in`` and x0's H is 0), then each chunk consumes
    ``standard_normal(n_sub)``. ``x0`` is one state (S,) shared by all realizations, or
    (S, R). Normals are drawn ``time_chunk_s`` at a time, so memory stays bounded.
    """
    ks = kernel_setup(cfg, record_period_s)
    S = ks.size
    stochastic = cfg.stochastic is not None
    if not stochastic and rngs is not None:
        raise ValueError("rngs given for a deterministic configuration")
    if stochastic and rngs is None:
        raise ValueError("a stochastic configuration needs one Generator per realization")
    R = 1 if rngs is None else len(rngs)
    x0 = np.asarray(x0, dtype=float)
    x = np.empty((S, R))
    x[:] = x0.reshape(S, -1) if x0.ndim == 1 else x0
    if stochastic and burn_in:
        sp = cfg.stochastic
        for r, g in enumerate(rngs):  # SteppedTwin: burn in only when H is exactly 0
            if x[2 * ks.n, r] == 0.0:
                x[2 * ks.n, r] = burn_in_h(g, cfg.omega_set, sp)
    n_rec = int(round(duration_s / ks.period_s))
    i_win = window_start_index(n_rec, ks.period_s, window_s)
    ib = 2 * ks.n - 1
    if i_win == 0:
        wmax = x[ib].copy()
        wmin = x[ib].copy()
    else:
        wmax = np.full(R, -np.inf)
        wmin = np.full(R, np.inf)
    blow = np.full(R, -1, dtype=np.int64)
    ctrl = np.zeros((4, R))
    chunk_records = max(1, int(round(time_chunk_s / ks.period_s)))
    sqdt = math.sqrt(cfg.dt_s)
    buf = np.zeros((R, chunk_records * ks.n_sub))  # per realization, contiguous: draws stay fast
    done = 0
    while done < n_rec:
        m = min(chunk_records, n_rec - done)
        steps = m * ks.n_sub
        if stochastic:
            for r, g in enumerate(rngs):
                g.standard_normal(out=buf[r, :steps])
        _kernel(ks.params, ks.cphi, ks.cw, x, buf, sqdt, m, ks.n_sub, done, i_win, ctrl, wmax, wmin, blow)
        done += m
    sev = np.asarray(severity_from_extrema(wmax, wmin, cfg.omega_set), dtype=float)
    sev[blow >= 0] = np.nan
    return BatchResult(severity=sev, w_max=wmax, w_min=wmin, blowup_index=blow, x_final=x, period_s=ks.period_s)


def deterministic_run(cfg: TwinConfig, duration_s: float, *, window_s: float = 60.0,
                      record_period_s: float = 0.01, x0: NDArray[np.float64] | None = None) -> BatchResult:
    """The deterministic spin-up run (from rest unless ``x0``) of ``cfg`` without noise."""
    det = replace(cfg, stochastic=None)
    if x0 is None:
        x0 = make_plant(det).rest_state()
    return run_batch(det, duration_s, x0, None, window_s=window_s, record_period_s=record_period_s)
