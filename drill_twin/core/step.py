"""THE integrator step of the twin, compiled once, for one realization or many.

Every path runs this code: the ROS plant and :class:`~drill_twin.core.plant.TwinPlant`
(held torque, R = 1), :func:`~drill_twin.core.simulate.simulate` (R = 1) and the Monte Carlo
(:mod:`~drill_twin.core.batch`, R realizations). The state is a ``(S, R)`` array
(:class:`~drill_twin.core.state.StateLayout`, S = 2 n + 3) with realizations contiguous, so
every inner loop runs over realizations and vectorises.

Stochastic Heun ("modified Euler"), fixed step: the same dW in predictor and corrector; the
noise multiplies only the bit speed, which carries no noise of its own, so Ito and
Stratonovich coincide. Deterministic runs have no normals, which is ordinary Heun (RK2).

Drive modes (``mode``):

- :data:`HELD`: a torque held over each chunk, given per realization (zero-order hold: the
  ROS plant, plug-in controller laws);
- :data:`SAMPLED`: the sampled PI (:func:`~drill_twin.core.controllers.pi_sample`) updated
  at the start of each chunk (a chunk is one control period);
- :data:`CONTINUOUS`: the paper's continuous PI (:func:`~drill_twin.core.controllers.pi_law`),
  its integral and ZTorque low-pass integrated with the plant.

``A x`` uses the nonzero band of the string's system matrix (K is a tridiagonal chain and
C = alpha M + beta K, so each velocity row has six nonzeros). A realization is flagged
(``blow``: the record index) when its state stops being finite or a node speed exceeds
``w_bound`` [rad/s] (physically impossible: the caller sets 100x the set speed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..config import TwinConfig
from .bitrock import law_magnitude, law_shape, law_vector, tanh_into, tanh_scale
from .controllers import CtrlCoeffs, ctrl_coeffs, pi_law, pi_sample
from .state import StateLayout
from .string import StringModel, build_model

__all__ = [
    "HELD",
    "SAMPLED",
    "CONTINUOUS",
    "StepCoeffs",
    "CompiledModel",
    "compile_model",
    "speed_bound",
    "advance",
    "drift",
    "REC_COLUMNS",
]

HELD, SAMPLED, CONTINUOUS = 0, 1, 2
REC_COLUMNS = ("w_bit", "w_top", "torque_top", "tob", "H")  # what the step records at chunk ends
SPEED_BOUND_FACTOR = 100.0  # a node speed beyond this many times the set speed is a blow-up


def speed_bound(omega_set: float) -> float:
    """Node speed [rad/s] beyond which the state is physically impossible (a numerical blow-up)."""
    return SPEED_BOUND_FACTOR * max(abs(float(omega_set)), 1.0)


class StepCoeffs(NamedTuple):
    """Scalars of the step other than the law's and the controller's."""

    dt: float  # step [s]
    stochastic: float  # 1.0: coupled process on
    a0m: float
    h: float
    nu1: float
    nu2: float
    inv_top: float  # 1 / top inertia [1/(kg m^2)]
    inv_bit: float  # 1 / bit-node inertia
    ir: float  # top inertia [kg m^2]
    period: float  # chunk (control period) length [s]


@dataclass(frozen=True)
class CompiledModel:
    """Everything the compiled step needs for one string, law and noise (not the operating point)."""

    layout: StateLayout
    coeffs: StepCoeffs
    law: int
    law_coeffs: NDArray[np.float64]
    cphi: NDArray[np.float64]  # (n, 3) band of A for the twist part of the velocity rows
    cw: NDArray[np.float64]  # (n, 3) band of A for the speed part
    n_sub: int  # steps per chunk
    model: StringModel

    @property
    def period_s(self) -> float:
        return self.coeffs.period


def _band(model: StringModel) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    A = model.A
    n = model.n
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
        raise ValueError("the system matrix is not a tridiagonal chain; the step cannot run it")
    return cphi, cw


def substeps(period_s: float, dt_s: float) -> int:
    return max(1, int(round(period_s / dt_s)))


def compile_model(model: StringModel, bitrock, stochastic, dt_s: float, period_s: float) -> CompiledModel:  # noqa: ANN001
    """Pack a string, a bit-rock law and (optionally) the coupled process for the step."""
    n_sub = substeps(period_s, dt_s)
    sp = stochastic
    coeffs = StepCoeffs(
        dt=float(dt_s),
        stochastic=0.0 if sp is None else 1.0,
        a0m=0.0 if sp is None else sp.a0m,
        h=0.0 if sp is None else sp.h,
        nu1=0.0 if sp is None else sp.nu1,
        nu2=0.0 if sp is None else sp.nu2,
        inv_top=1.0 / float(model.inertia[0]),
        inv_bit=1.0 / float(model.inertia[-1]),
        ir=float(model.inertia[0]),
        period=n_sub * float(dt_s),
    )
    law, lc = law_vector(bitrock)
    cphi, cw = _band(model)
    return CompiledModel(StateLayout(model.n), coeffs, law, lc, cphi, cw, n_sub, model)


def compile_twin(cfg: TwinConfig, period_s: float) -> CompiledModel:
    """:func:`compile_model` for a :class:`TwinConfig`, chunked in ``period_s`` pieces."""
    return compile_model(build_model(cfg.string), cfg.bitrock, cfg.stochastic, cfg.dt_s, period_s)


# --------------------------------------------------------------------------- compiled parts
@njit(cache=True, inline="always", error_model="numpy")
def _top_row(cphi, cw, x, n, r):
    """(A x)[top speed row] of realization r: minus the string torque on the top drive over Ir."""
    return cphi[0, 1] * x[0, r] + cphi[0, 2] * x[1, r] + cw[0, 1] * x[n, r] + cw[0, 2] * x[n + 1, r]


@njit(cache=True, inline="always", error_model="numpy")
def _drift(sc, law, lc, cc, mode, cphi, cw, wr, x, held, out, n, R, yb, tb, bits):
    """Drift dx/dt of x (S, R) into out (S, R), velocity and extra rows only.

    The twist rows are (A x)[i] = x[n + i] exactly: callers read x[n + i] instead of out[i].
    """
    it = n
    ib = 2 * n - 1
    ih = 2 * n
    iz = 2 * n + 1
    ilp = 2 * n + 2
    for r in range(R):
        out[n, r] = _top_row(cphi, cw, x, n, r)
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
    inv_top = sc.inv_top
    if mode == CONTINUOUS:
        mir = -sc.ir
        for r in range(R):
            u, dz, dlp = pi_law(cc, x[it, r], mir * out[it, r], x[iz, r], x[ilp, r])
            out[iz, r] = dz
            out[ilp, r] = dlp
            out[it, r] += u * inv_top
    else:
        for r in range(R):
            out[it, r] += held[r] * inv_top
            out[iz, r] = 0.0
            out[ilp, r] = 0.0
    k = tanh_scale(law, lc)
    for r in range(R):
        yb[r] = k * x[ib, r]
    tanh_into(yb, tb, bits)
    inv_bit = sc.inv_bit
    if sc.stochastic != 0.0:
        a0m, h, mnu1 = sc.a0m, sc.h, -sc.nu1
        for r in range(R):
            w = x[ib, r]
            H = x[ih, r]
            out[ih, r] = mnu1 * w * w * H
            out[ib, r] -= wr * law_magnitude(law, lc, True, a0m, h + H) * law_shape(law, lc, w, tb[r]) * inv_bit
    else:
        for r in range(R):
            w = x[ib, r]
            out[ih, r] = 0.0
            out[ib, r] -= wr * law_magnitude(law, lc, False, 0.0, 1.0) * law_shape(law, lc, w, tb[r]) * inv_bit


@njit(cache=True, error_model="numpy")
def _record(sc, law, lc, cc, mode, cphi, cw, wr, x, held, rec, row, n, R, yb, tb, bits):
    """rec[row] = (w_bit, w_top, drive torque, TOB, H) per realization (see REC_COLUMNS)."""
    ib = 2 * n - 1
    ih = 2 * n
    k = tanh_scale(law, lc)
    for r in range(R):
        yb[r] = k * x[ib, r]
    tanh_into(yb, tb, bits)
    st = sc.stochastic != 0.0
    for r in range(R):
        w = x[ib, r]
        H = x[ih, r]
        rec[row, 0, r] = w
        rec[row, 1, r] = x[n, r]
        if mode == CONTINUOUS:
            t_hat = -sc.ir * _top_row(cphi, cw, x, n, r)
            rec[row, 2, r] = pi_law(cc, x[n, r], t_hat, x[2 * n + 1, r], x[2 * n + 2, r])[0]
        else:
            rec[row, 2, r] = held[r]
        rec[row, 3, r] = wr * law_magnitude(law, lc, st, sc.a0m, sc.h + H) * law_shape(law, lc, w, tb[r])
        rec[row, 4, r] = H


BLOCK = 32  # realizations per cache block: 4 working arrays of (2n+3) x 32 doubles fit in L1


@njit(cache=True, error_model="numpy", nogil=True)
def _advance(sc, law, lc, cc, mode, cphi, cw, wr, w_bound, x, z, sqdt, n_chunks, n_sub, rec0, i_win, ctrl,
             wmax, wmin, blow, rec):
    """Run :func:`_advance_block` on cache-sized blocks of realizations (see :func:`advance`)."""
    R = x.shape[1]
    steps = n_chunks * n_sub
    noisy = z.shape[1] > 0
    recording = rec.shape[0] > 0
    for b0 in range(0, R, BLOCK):
        b1 = min(R, b0 + BLOCK)
        nb = b1 - b0
        dW = np.zeros((steps if noisy else 0, nb))
        if noisy:
            for r in range(nb):
                for k in range(steps):
                    dW[k, r] = sqdt * z[b0 + r, k]
        xb = np.ascontiguousarray(x[:, b0:b1])
        cb = np.ascontiguousarray(ctrl[:, b0:b1])
        hi = np.ascontiguousarray(wmax[b0:b1])
        lo = np.ascontiguousarray(wmin[b0:b1])
        bl = np.ascontiguousarray(blow[b0:b1])
        rb = np.ascontiguousarray(rec[:, :, b0:b1]) if recording else rec[:, :, 0:0]
        _advance_block(sc, law, lc, cc, mode, cphi, cw, wr, w_bound, xb, dW, n_chunks, n_sub, rec0, i_win, cb,
                       hi, lo, bl, rb)
        x[:, b0:b1] = xb
        ctrl[:, b0:b1] = cb
        wmax[b0:b1] = hi
        wmin[b0:b1] = lo
        blow[b0:b1] = bl
        if recording:
            rec[:, :, b0:b1] = rb


@njit(cache=True, error_model="numpy", nogil=True)
def _advance_block(sc, law, lc, cc, mode, cphi, cw, wr, w_bound, x, dW, n_chunks, n_sub, rec0, i_win, ctrl,
                   wmax, wmin, blow, rec):
    S, R = x.shape
    n = (S - 3) // 2
    ib = 2 * n - 1
    ih = 2 * n
    iz = 2 * n + 1
    ilp = 2 * n + 2
    dt = sc.dt
    hdt = 0.5 * dt
    nu2 = sc.nu2
    noisy = dW.shape[0] > 0
    recording = rec.shape[0] > 0
    k1 = np.zeros((S, R))
    k2 = np.zeros((S, R))
    xp = np.empty((S, R))
    g1 = np.zeros(R)
    yb = np.empty(R)
    tb = np.empty(R)
    bits = np.empty(R, dtype=np.int64)
    held = ctrl[3]
    for c in range(n_chunks):
        if mode == SAMPLED:  # the sampled PI at the start of each control period
            for r in range(R):
                torque, zn, lpn = pi_sample(cc, sc.period, sc.ir, x[n, r], ctrl[0, r], ctrl[1, r],
                                            ctrl[2, r] != 0.0, x[iz, r], x[ilp, r])
                x[iz, r] = zn
                x[ilp, r] = lpn
                ctrl[0, r] = x[n, r]
                ctrl[1, r] = torque
                ctrl[2, r] = 1.0
                held[r] = torque
        if recording and c == 0 and rec0 == 0:
            _record(sc, law, lc, cc, mode, cphi, cw, wr, x, held, rec, 0, n, R, yb, tb, bits)
        for s in range(n_sub):
            k = c * n_sub + s
            _drift(sc, law, lc, cc, mode, cphi, cw, wr, x, held, k1, n, R, yb, tb, bits)
            for i in range(n):  # twist rows: k1[i] = x[n + i]
                for r in range(R):
                    xp[i, r] = x[n + i, r] * dt + x[i, r]
            for i in range(n, S):
                for r in range(R):
                    xp[i, r] = k1[i, r] * dt + x[i, r]
            if noisy:
                for r in range(R):
                    g1[r] = nu2 * x[ib, r]
                    xp[ih, r] += g1[r] * dW[k, r]
            _drift(sc, law, lc, cc, mode, cphi, cw, wr, xp, held, k2, n, R, yb, tb, bits)
            for i in range(n):  # twist rows first (k1 = x[n + i], k2 = xp[n + i]), then the rest
                for r in range(R):
                    x[i, r] += (x[n + i, r] + xp[n + i, r]) * hdt
            for i in range(n, S):  # (held/sampled: dz = dlp = 0, so z and lp stay exactly)
                for r in range(R):
                    x[i, r] += (k1[i, r] + k2[i, r]) * hdt
            if noisy:
                for r in range(R):
                    x[ih, r] += 0.5 * (g1[r] + nu2 * xp[ib, r]) * dW[k, r]
        rec_i = rec0 + c + 1
        for r in range(R):
            if blow[r] < 0:
                ok = True
                for i in range(S):
                    if not math.isfinite(x[i, r]):
                        ok = False
                for i in range(n, 2 * n):
                    if abs(x[i, r]) > w_bound:
                        ok = False
                if not ok:
                    blow[r] = rec_i
        if rec_i >= i_win:
            for r in range(R):
                w = x[ib, r]
                if w > wmax[r]:
                    wmax[r] = w
                if w < wmin[r]:
                    wmin[r] = w
        if recording:
            _record(sc, law, lc, cc, mode, cphi, cw, wr, x, held, rec, c + 1, n, R, yb, tb, bits)


@njit(cache=True, error_model="numpy")
def _drift_full(sc, law, lc, cc, mode, cphi, cw, wr, x, held):
    S, R = x.shape
    n = (S - 3) // 2
    out = np.zeros((S, R))
    _drift(sc, law, lc, cc, mode, cphi, cw, wr, x, held, out, n, R, np.empty(R), np.empty(R),
           np.empty(R, dtype=np.int64))
    for i in range(n):
        for r in range(R):
            out[i, r] = x[n + i, r]
    return out


# --------------------------------------------------------------------------- Python entry points
_NO_CTRL = CtrlCoeffs(0.0, 0.0, 0.0, math.inf, 0.0, 0.0, 1.0, 1.0)
_NO_REC = np.zeros((0, len(REC_COLUMNS), 1))


def advance(cm: CompiledModel, x: NDArray[np.float64], wob_n: float, n_chunks: int, *,
            mode: int = HELD, cc: CtrlCoeffs | None = None, ctrl: NDArray[np.float64] | None = None,
            normals: NDArray[np.float64] | None = None, sqdt: float | None = None, w_bound: float = math.inf,
            rec0: int = 0, i_win: int = 0, wmax: NDArray[np.float64] | None = None,
            wmin: NDArray[np.float64] | None = None, blow: NDArray[np.int64] | None = None,
            rec: NDArray[np.float64] | None = None) -> None:
    """Advance ``x`` (S, R) in place by ``n_chunks`` chunks of ``cm.n_sub`` steps.

    ``ctrl`` (4, R) is the drive's memory (previous top speed, previous torque, has-previous
    flag, held torque): for :data:`HELD` set ``ctrl[3]`` to the torques to hold. ``normals``
    (R, >= n_chunks * n_sub) are standard normals in draw order (the Wiener increments are
    ``sqdt * normals``; ``sqdt`` defaults to sqrt(dt)); None for a deterministic run.
    ``rec0`` is the record index before the first chunk; chunk ends with index >= ``i_win``
    update the running bit-speed extrema ``wmax``/``wmin``; ``blow`` (R,) is set to the
    record index where a realization blew up (left alone while it is >= 0 or while fine).
    ``rec`` (n_chunks + 1, 5, R) receives :data:`REC_COLUMNS` at the start (when rec0 == 0)
    and after every chunk.
    """
    S, R = x.shape
    if ctrl is None:
        ctrl = np.zeros((4, R))
    if wmax is None:
        wmax = np.full(R, -np.inf)
    if wmin is None:
        wmin = np.full(R, np.inf)
    if blow is None:
        blow = np.full(R, -1, dtype=np.int64)
    z = np.zeros((R, 0)) if normals is None else normals
    _advance(cm.coeffs, cm.law, cm.law_coeffs, _NO_CTRL if cc is None else cc, mode, cm.cphi, cm.cw,
             wob_n * cm.model.bit_radius_m, float(w_bound), x, z, math.sqrt(cm.coeffs.dt) if sqdt is None else sqdt,
             int(n_chunks), cm.n_sub, int(rec0), int(i_win), ctrl, wmax, wmin, blow,
             _NO_REC if rec is None else rec)


def drift(cm: CompiledModel, x: NDArray[np.float64], wob_n: float, *, torque: float | None = None,
          cc: CtrlCoeffs | None = None) -> NDArray[np.float64]:
    """Deterministic right-hand side dx/dt of one state (S,): held ``torque`` or the continuous PI ``cc``."""
    xs = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(-1, 1))
    mode = HELD if torque is not None else CONTINUOUS
    held = np.array([0.0 if torque is None else float(torque)])
    return _drift_full(cm.coeffs, cm.law, cm.law_coeffs, _NO_CTRL if cc is None else cc, mode, cm.cphi, cm.cw,
                       wob_n * cm.model.bit_radius_m, xs, held)[:, 0]


def controller_coeffs(cfg: TwinConfig, omega_set: float | None = None) -> CtrlCoeffs:
    """The PI coefficients of ``cfg``'s controller (at ``omega_set`` [rad/s], default the set speed)."""
    return ctrl_coeffs(cfg.controller, cfg.omega_set if omega_set is None else omega_set, cfg.string.pipe_impedance)
