"""THE integrator step of the twin, compiled once, for one realization or many.

Every path runs this code: the ROS plant and :class:`~drill_twin.core.plant.SteppedTwin`
(held torque, R = 1), :func:`~drill_twin.core.simulate.simulate` (R = 1) and the Monte Carlo
(:mod:`~drill_twin.core.batch`, R realizations). The state is a ``(S, R)`` array
(:class:`~drill_twin.core.state.StateLayout`, S = 2 n + 3). The step takes it LANES = 8
realizations at a time, one explicit AVX-512 vector per state row (:mod:`.simd`), with fused
multiply-adds; the predictor and the corrector are each one pass over the rows. Lanes never
mix, so R = 1 runs in lane 0 of the same code and a realization gets the same bits alone or in
any batch. The Wiener increments come from counter-based normals drawn in the step
(:mod:`.normals`) or are handed in.

Stochastic Heun ("modified Euler"), fixed step: the same dW in predictor and corrector; the
noise multiplies only the bit speed, which carries no noise of its own, so Ito and
Stratonovich coincide. Deterministic runs have no normals, which is ordinary Heun (RK2).

Drive modes (``mode``):

- :data:`HELD`: a torque held over each chunk, given per realization (zero-order hold: the
  ROS plant, plug-in controller laws);
- :data:`SAMPLED`: the sampled PI (:func:`~drill_twin.core.controllers.pi_sample`) updated
  at the start of each chunk (a chunk is one control period);
- :data:`CONTINUOUS`: the paper's continuous PI (:func:`~drill_twin.core.controllers.pi_law`),
  its integral and ZTorque low-pass integrated with the plant;
- :data:`PRESCRIBED`: no drive law: node 0 moves with the acceleration held over each chunk
  [rad/s^2] (a kinematic constraint: replaying a logged top speed, piecewise linear per chunk,
  :mod:`~drill_twin.core.replay`); the recorded top torque is the one that motion takes.

``A x`` uses the nonzero band of the string's system matrix (K is a tridiagonal chain and
C = alpha M + beta K, so each velocity row has six nonzeros). A realization is flagged
(``blow``: the record index) when its state stops being finite or a node speed exceeds
``w_bound`` [rad/s] (physically impossible: the caller sets 100x the set speed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
from .jit import njit
from numpy.typing import NDArray

from ..config import TwinConfig
from .bitrock import law_vector, vlaw
from .controllers import CtrlCoeffs, ctrl_coeffs, pi_law, pi_sample
from .normals import fill_lanes
from .simd import LANES, fma, lane, splat, uload, vabs, vload, vload2, vmax, vstore, vstore2
from .state import StateLayout, StateRows
from .string import StringModel, build_model

__all__ = [
    "HELD",
    "SAMPLED",
    "CONTINUOUS",
    "PRESCRIBED",
    "StepCoeffs",
    "StepModel",
    "Drive",
    "Schedule",
    "LaneArrays",
    "CompiledModel",
    "compile_model",
    "speed_bound",
    "advance",
    "drift",
    "REC_COLUMNS",
    "held_runner",
    "ctrl_rows",
    "to_blocks",
    "from_blocks",
]

HELD, SAMPLED, CONTINUOUS = 0, 1, 2
PRESCRIBED = 3  # node 0 follows a held acceleration (a logged top speed replayed)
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


# The compiled step's arguments: four named tuples (numba takes them as structs; the kernel reads
# their fields as plain values), then where the call is in its run's records (rec0, rec), the two
# values that change from call to call where a run is advanced one chunk per call (the plug-in
# loop, the replay).
class StepModel(NamedTuple):
    """The string, the law and the noise as the step reads them, fixed per :class:`CompiledModel`
    (:attr:`CompiledModel.kernel`)."""

    sc: StepCoeffs
    law: int  # the bit-rock law's id (bitrock.LAW_ID)
    lc: tuple[float, float, float, float, float]  # its packed coefficients (bitrock.law_vector)
    cphi: NDArray[np.float64]  # (n, 3) band of A for the twist part of the velocity rows
    cw: NDArray[np.float64]  # (n, 3) band of A for the speed part
    rows: StateRows  # the state's rows (StateLayout.rows)
    n_sub: int  # steps per chunk


class Drive(NamedTuple):
    """How node 0 is driven over one call, and the load at the bit."""

    mode: int  # HELD, SAMPLED, CONTINUOUS or PRESCRIBED
    cc: CtrlCoeffs  # the PI's coefficients (SAMPLED, CONTINUOUS; unused otherwise)
    wr: float  # WOB times bit radius [N m]


class Schedule(NamedTuple):
    """What one call runs and watches (see :func:`advance`)."""

    n_chunks: int  # chunks of n_sub steps
    i_win: int  # chunk ends with a record index >= i_win update the bit-speed extrema
    sqdt: float  # the Wiener increments are sqdt times the normals
    w_bound: float  # a node speed beyond this is a blow-up [rad/s]
    blocked: bool  # x and ctrl are in block order (to_blocks), not (rows, R)


class LaneArrays(NamedTuple):
    """The realizations' arrays, read and updated in place (see :func:`advance`)."""

    x: NDArray[np.float64]  # the states (S, R), or (R / L, S L) when blocked
    ctrl: NDArray[np.float64]  # the drive's memory (4 + D, R), or (R / L, (4 + D) L) when blocked
    z: NDArray[np.float64]  # handed-in normals (R, steps); (R, 0) when drawn in the step or none
    streams: NDArray[np.uint64]  # (R, 4) counter-based streams; (0, 4) when none
    wmax: NDArray[np.float64]  # (R,) running bit-speed extrema
    wmin: NDArray[np.float64]
    blow: NDArray[np.int64]  # (R,) the record index of a blow-up, -1 while none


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

    @cached_property
    def kernel(self) -> StepModel:
        """This model as the compiled step takes it (every scalar its one type: one overload serves every model)."""
        return StepModel(StepCoeffs(*(float(c) for c in self.coeffs)), int(self.law),
                         tuple(float(c) for c in self.law_coeffs), self.cphi, self.cw, self.layout.rows,
                         int(self.n_sub))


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
# A block is LANES realizations (one vector per state row). Its arrays are flat, row i at
# [i * L, (i + 1) * L): x (the state), k1 (the predictor's slopes), xp (the predicted state).
L = LANES


@njit(cache=True, inline="always", error_model="numpy")
def _row(a0, a1, a2, b0, b1, b2, pm, p0, p1, wm, w0, w1):
    """(A x) of one velocity row: its three twist and three speed neighbours (fused, left to right)."""
    v = fma(a1, p0, a0 * pm)
    v = fma(a2, p1, v)
    v = fma(b0, wm, v)
    v = fma(b1, w0, v)
    return fma(b2, w1, v)


@njit(cache=True, inline="always", error_model="numpy")
def _top(sc, d, row, w, held, z, lp):
    """(top-drive acceleration, dz/dt, dlp/dt) given the top row of A x: the drive torque over Ir."""
    if d.mode == CONTINUOUS:
        u, dz, dlp = pi_law(d.cc, w, -sc.ir * row, z, lp)
        return fma(u, sc.inv_top, row), dz, dlp
    zero = splat(0.0)
    if d.mode == PRESCRIBED:  # a kinematic constraint: held is node 0's acceleration
        return held, zero, zero
    return fma(held, sc.inv_top, row), zero, zero


@njit(cache=True, inline="always", error_model="numpy")
def _bit(m, d, row, w, H):
    """(bit acceleration, dH/dt) given the bit row of A x: minus the torque on bit over the bit inertia."""
    sc = m.sc
    if sc.stochastic != 0.0:
        tb = vlaw(m.law, m.lc, w, H + sc.h, True, sc.a0m)
        return fma(-d.wr * sc.inv_bit, tb, row), (-sc.nu1 * w) * w * H
    tb = vlaw(m.law, m.lc, w, splat(1.0), False, 0.0)
    return fma(-d.wr * sc.inv_bit, tb, row), splat(0.0)


@njit(cache=True, inline="always", error_model="numpy")
def _predict(m, d, x, held, k1, xp, dt):
    """Slopes k1 = f(x) (velocity and extra rows) and xp = x + dt k1 (all rows), one pass over the rows."""
    cphi, cw = m.cphi, m.cw
    n = m.rows.n
    it = m.rows.top_w * L
    ih = m.rows.h * L
    iz = m.rows.z * L
    ilp = m.rows.lp * L
    zero = splat(0.0)
    p0 = vload(x, 0)
    p1 = vload(x, L)
    w0 = vload(x, it)
    w1 = vload(x, it + L)
    z = vload(x, iz)
    lp = vload(x, ilp)
    acc, dz, dlp = _top(m.sc, d, _row(0.0, cphi[0, 1], cphi[0, 2], 0.0, cw[0, 1], cw[0, 2],
                                      zero, p0, p1, zero, w0, w1), w0, vload(held, 0), z, lp)
    vstore(k1, it, acc)
    vstore(xp, it, fma(acc, dt, w0))
    vstore(xp, 0, fma(w0, dt, p0))
    vstore(k1, iz, dz)
    vstore(k1, ilp, dlp)
    vstore(xp, iz, fma(dz, dt, z))
    vstore(xp, ilp, fma(dlp, dt, lp))
    pm, p0, wm, w0 = p0, p1, w0, w1
    for i in range(1, n - 1):
        p1 = vload(x, (i + 1) * L)
        w1 = vload(x, it + (i + 1) * L)
        acc = _row(cphi[i, 0], cphi[i, 1], cphi[i, 2], cw[i, 0], cw[i, 1], cw[i, 2], pm, p0, p1, wm, w0, w1)
        vstore(k1, it + i * L, acc)
        vstore(xp, it + i * L, fma(acc, dt, w0))
        vstore(xp, i * L, fma(w0, dt, p0))
        pm, p0, wm, w0 = p0, p1, w0, w1
    j = n - 1
    H = vload(x, ih)
    acc, dh = _bit(m, d, _row(cphi[j, 0], cphi[j, 1], 0.0, cw[j, 0], cw[j, 1], 0.0,
                              pm, p0, zero, wm, w0, zero), w0, H)
    vstore(k1, it + j * L, acc)
    vstore(xp, it + j * L, fma(acc, dt, w0))
    vstore(xp, j * L, fma(w0, dt, p0))
    vstore(k1, ih, dh)
    vstore(xp, ih, fma(dh, dt, H))


@njit(cache=True, inline="always", error_model="numpy")
def _correct(m, d, xp, held, k1, x, hdt):
    """x += hdt (k1 + f(xp)) (twist rows: hdt (w + wp)), one pass over the rows."""
    cphi, cw = m.cphi, m.cw
    n = m.rows.n
    it = m.rows.top_w * L
    ih = m.rows.h * L
    iz = m.rows.z * L
    ilp = m.rows.lp * L
    zero = splat(0.0)
    p0 = vload(xp, 0)
    p1 = vload(xp, L)
    w0 = vload(xp, it)
    w1 = vload(xp, it + L)
    acc, dz, dlp = _top(m.sc, d, _row(0.0, cphi[0, 1], cphi[0, 2], 0.0, cw[0, 1], cw[0, 2],
                                      zero, p0, p1, zero, w0, w1), w0, vload(held, 0), vload(xp, iz),
                        vload(xp, ilp))
    wx = vload(x, it)
    vstore(x, it, fma(vload(k1, it) + acc, hdt, wx))
    vstore(x, 0, fma(wx + w0, hdt, vload(x, 0)))
    if d.mode == CONTINUOUS:  # (held/sampled: dz = dlp = 0, so z and lp stay exactly)
        vstore(x, iz, fma(vload(k1, iz) + dz, hdt, vload(x, iz)))
        vstore(x, ilp, fma(vload(k1, ilp) + dlp, hdt, vload(x, ilp)))
    pm, p0, wm, w0 = p0, p1, w0, w1
    for i in range(1, n - 1):
        p1 = vload(xp, (i + 1) * L)
        w1 = vload(xp, it + (i + 1) * L)
        acc = _row(cphi[i, 0], cphi[i, 1], cphi[i, 2], cw[i, 0], cw[i, 1], cw[i, 2], pm, p0, p1, wm, w0, w1)
        wx = vload(x, it + i * L)
        vstore(x, it + i * L, fma(vload(k1, it + i * L) + acc, hdt, wx))
        vstore(x, i * L, fma(wx + w0, hdt, vload(x, i * L)))
        pm, p0, wm, w0 = p0, p1, w0, w1
    j = n - 1
    acc, dh = _bit(m, d, _row(cphi[j, 0], cphi[j, 1], 0.0, cw[j, 0], cw[j, 1], 0.0,
                              pm, p0, zero, wm, w0, zero), w0, vload(xp, ih))
    wx = vload(x, it + j * L)
    vstore(x, it + j * L, fma(vload(k1, it + j * L) + acc, hdt, wx))
    vstore(x, j * L, fma(wx + w0, hdt, vload(x, j * L)))
    vstore(x, ih, fma(vload(k1, ih) + dh, hdt, vload(x, ih)))


@njit(cache=True, inline="always", error_model="numpy")
def _record(m, d, x, held, rec, row, nb, buf):
    """rec[row] = (w_bit, w_top, drive torque, TOB, H) of the block's first nb lanes (see REC_COLUMNS)."""
    sc, cphi, cw = m.sc, m.cphi, m.cw
    it = m.rows.top_w * L
    ib = m.rows.bit_w * L
    ih = m.rows.h * L
    wt = vload(x, it)
    wb = vload(x, ib)
    H = vload(x, ih)
    if d.mode == CONTINUOUS:
        top = _row(0.0, cphi[0, 1], cphi[0, 2], 0.0, cw[0, 1], cw[0, 2], splat(0.0), vload(x, 0), vload(x, L),
                   splat(0.0), wt, vload(x, it + L))
        u = pi_law(d.cc, wt, -sc.ir * top, vload(x, m.rows.z * L), vload(x, m.rows.lp * L))[0]
    elif d.mode == PRESCRIBED:  # the drive torque the prescribed motion takes: Ir (a - (A x)_top)
        top = _row(0.0, cphi[0, 1], cphi[0, 2], 0.0, cw[0, 1], cw[0, 2], splat(0.0), vload(x, 0), vload(x, L),
                   splat(0.0), wt, vload(x, it + L))
        u = sc.ir * (vload(held, 0) - top)
    else:
        u = vload(held, 0)
    if sc.stochastic != 0.0:
        tb = d.wr * vlaw(m.law, m.lc, wb, H + sc.h, True, sc.a0m)
    else:
        tb = d.wr * vlaw(m.law, m.lc, wb, splat(1.0), False, 0.0)
    vstore(buf, 0, wb)
    vstore(buf, L, wt)
    vstore(buf, 2 * L, u)
    vstore(buf, 3 * L, tb)
    vstore(buf, 4 * L, H)
    for j in range(5):
        for r in range(nb):
            rec[row, j, r] = buf[j * L + r]


@njit(cache=True, error_model="numpy", nogil=True)
def _advance(m, d, s, a, rec0, rec_all):
    """Advance blocks of LANES realizations of ``a.x`` one after the other (see :func:`advance`):
    ``m`` the :class:`StepModel`, ``d`` the :class:`Drive`, ``s`` the :class:`Schedule`, ``a`` the
    :class:`LaneArrays`; ``rec0`` the record index before the first chunk, ``rec_all``
    (n_chunks + 1, 5, R) the records (:data:`REC_COLUMNS` at rec0 when it is 0, then after every
    chunk), or (0, 5, 1) for none.

    A block's state is copied into flat arrays (x (S L), ctrl (4 L); row i at [i L, (i + 1) L)),
    advanced, and copied back; a last, partial block is padded with copies of its last
    realization (their results are dropped). a.x and a.ctrl are (S, R) and (4, R), or, when
    ``s.blocked``, already in block order (R / L blocks, S L) and (R / L, 4 L) (:func:`to_blocks`:
    the plug-in loop keeps them so between its calls). The Wiener increments are s.sqdt times the
    normals: drawn here from the lanes' streams when ``a.streams`` (R, 4: seed, g, r, position) is
    given, else read from ``a.z`` (R, steps, in draw order; empty when deterministic).
    """
    sc = m.sc
    mode, cc = d.mode, d.cc
    n_sub, n_chunks, i_win, blocked = m.n_sub, s.n_chunks, s.i_win, s.blocked
    x_all, ctrl_all, z, streams = a.x, a.ctrl, a.z, a.streams
    wmax_all, wmin_all, blow_all = a.wmax, a.wmin, a.blow
    R = wmax_all.size
    S = m.rows.size
    if (x_all.shape[1] != S * L) if blocked else (x_all.shape[0] != S):
        raise ValueError("the state's rows are not the model's layout")
    C = ctrl_all.shape[1] // L if blocked else ctrl_all.shape[0]  # 4 + the delay line's length
    nd = C - 4
    it = m.rows.top_w * L
    ib = m.rows.bit_w * L
    ih = m.rows.h * L
    iz = m.rows.z * L
    ilp = m.rows.lp * L
    dt = sc.dt
    hdt = 0.5 * dt
    nu2 = sc.nu2
    sqdt = s.sqdt
    w_bound = s.w_bound
    gen = streams.shape[0] > 0
    noisy = gen or z.shape[1] > 0
    recording = rec_all.shape[0] > 0
    # the block's working arrays, allocated once here (separate allocations: LLVM knows they do not overlap)
    x = np.empty(S * L)
    ctrl = np.empty(C * L)
    kw = np.zeros(5 * L, dtype=np.uint64)
    blow = np.empty(L, dtype=np.int64)
    wmax = np.empty(L)
    wmin = np.empty(L)
    k1 = np.zeros(S * L)
    xp = np.empty(S * L)
    held = np.empty(L)
    buf = np.empty(5 * L)
    dwc = np.zeros(n_sub * L)
    seq = np.empty((2 * (n_sub // 2) + 2) * L)
    for b0 in range(0, R, L):
        nb = min(L, R - b0)
        if blocked:
            for i in range(S):
                vstore(x, i * L, vload2(x_all, b0 // L, i * L))
            for i in range(C):
                vstore(ctrl, i * L, vload2(ctrl_all, b0 // L, i * L))
        elif nb == L:  # row by row: x_all[i, b0:b0 + L] is contiguous
            for i in range(S):
                vstore(x, i * L, vload2(x_all, i, b0))
            for i in range(C):
                vstore(ctrl, i * L, vload2(ctrl_all, i, b0))
        else:
            for i in range(S):
                for r in range(L):
                    x[i * L + r] = x_all[i, b0 + min(r, nb - 1)]
            for i in range(C):
                for r in range(L):
                    ctrl[i * L + r] = ctrl_all[i, b0 + min(r, nb - 1)]
        for r in range(L):
            rr = b0 + min(r, nb - 1)
            blow[r] = blow_all[rr]
            wmax[r] = wmax_all[rr]
            wmin[r] = wmin_all[rr]
            held[r] = ctrl[3 * L + r]
            if gen:
                kw[r] = streams[rr, 0] & np.uint64(0xFFFFFFFF)
                kw[L + r] = streams[rr, 0] >> np.uint64(32)
                kw[2 * L + r] = streams[rr, 1]
                kw[3 * L + r] = streams[rr, 2]
                kw[4 * L + r] = streams[rr, 3]
        rec = rec_all[:, :, b0:b0 + nb] if recording else rec_all
        # ---- n_chunks chunks of n_sub steps of this block
        for c in range(n_chunks):
            if mode == SAMPLED:  # the sampled PI at the start of each control period (scalar: controller_node's bits)
                for r in range(L):
                    torque, zn, lpn = pi_sample(cc, sc.period, sc.ir, x[it + r], ctrl[r], ctrl[L + r],
                                                ctrl[2 * L + r] != 0.0, x[iz + r], x[ilp + r])
                    x[iz + r] = zn
                    x[ilp + r] = lpn
                    if nd > 0:  # the delay line (rows 4..): sample k's command is applied over period k + nd
                        if ctrl[2 * L + r] == 0.0:  # the first sample: the line starts full of its command
                            for j in range(nd):
                                ctrl[(4 + j) * L + r] = torque
                        applied = ctrl[4 * L + r]
                        for j in range(nd - 1):
                            ctrl[(4 + j) * L + r] = ctrl[(5 + j) * L + r]
                        ctrl[(3 + nd) * L + r] = torque
                        torque = applied
                    ctrl[r] = x[it + r]
                    ctrl[L + r] = torque  # the torque applied over this period (ZTorque's estimate reads it)
                    ctrl[2 * L + r] = 1.0
                    ctrl[3 * L + r] = torque
                    held[r] = torque
            if recording and c == 0 and rec0 == 0:
                _record(m, d, x, held, rec, 0, nb, buf)
            if gen:
                fill_lanes(uload(kw, 0), uload(kw, L), uload(kw, 2 * L), uload(kw, 3 * L),
                           uload(kw, 4 * L) + np.uint64(c * n_sub), n_sub, sqdt, seq, dwc)
            elif noisy:
                for r in range(L):
                    rr = b0 + min(r, nb - 1)
                    for k in range(n_sub):
                        dwc[k * L + r] = sqdt * z[rr, c * n_sub + k]
            for k in range(n_sub):
                _predict(m, d, x, held, k1, xp, dt)
                if noisy:
                    dw = vload(dwc, k * L)
                    g1 = nu2 * vload(x, ib)
                    vstore(xp, ih, fma(g1, dw, vload(xp, ih)))
                _correct(m, d, xp, held, k1, x, hdt)
                if noisy:
                    vstore(x, ih, fma(0.5 * (g1 + nu2 * vload(xp, ib)), dw, vload(x, ih)))
            rec_i = rec0 + c + 1
            bad = splat(0.0)  # NaN in a lane where any row is not finite (inf * 0 = NaN)
            for i in range(S):
                bad = fma(vload(x, i * L), 0.0, bad)
            top = splat(0.0)
            for i in range(m.rows.top_w, m.rows.bit_w + 1):  # the node speeds
                top = vmax(top, vabs(vload(x, i * L)))
            for r in range(L):
                if blow[r] < 0:
                    b = lane(bad, r)
                    if b != b or lane(top, r) > w_bound:
                        blow[r] = rec_i
            if rec_i >= i_win:
                for r in range(L):
                    w = x[ib + r]
                    if w > wmax[r]:
                        wmax[r] = w
                    if w < wmin[r]:
                        wmin[r] = w
            if recording:
                _record(m, d, x, held, rec, c + 1, nb, buf)
        if blocked:
            for i in range(S):
                vstore2(x_all, b0 // L, i * L, vload(x, i * L))
            for i in range(C):
                vstore2(ctrl_all, b0 // L, i * L, vload(ctrl, i * L))
        elif nb == L:
            for i in range(S):
                vstore2(x_all, i, b0, vload(x, i * L))
            for i in range(C):
                vstore2(ctrl_all, i, b0, vload(ctrl, i * L))
        else:
            for i in range(S):
                for r in range(nb):
                    x_all[i, b0 + r] = x[i * L + r]
            for i in range(C):
                for r in range(nb):
                    ctrl_all[i, b0 + r] = ctrl[i * L + r]
        for r in range(nb):
            rr = b0 + r
            blow_all[rr] = blow[r]
            wmax_all[rr] = wmax[r]
            wmin_all[rr] = wmin[r]
            if gen:
                streams[rr, 3] += np.uint64(n_chunks * n_sub)


@njit(cache=True, error_model="numpy")
def _drift_full(m, d, x, held):
    """dx/dt of one state x (S,): :func:`_predict` on a block with x in every lane, dt = 0."""
    S = m.rows.size
    if x.size != S:
        raise ValueError("the state's rows are not the model's layout")
    xb = np.empty(S * L)
    hb = np.empty(L)
    for i in range(S):
        for r in range(L):
            xb[i * L + r] = x[i]
    for r in range(L):
        hb[r] = held[0]
    k1 = np.zeros(S * L)
    xp = np.empty(S * L)
    _predict(m, d, xb, hb, k1, xp, 0.0)
    out = np.empty(S)
    for i in range(m.rows.n):  # d phi / dt = w
        out[i] = x[m.rows.top_w + i]
    for i in range(m.rows.top_w, S):
        out[i] = k1[i * L]
    return out


# --------------------------------------------------------------------------- Python entry points
_NO_CTRL = CtrlCoeffs(0.0, 0.0, 0.0, math.inf, 0.0, 0.0, 1.0, 1.0)
_NO_REC = np.zeros((0, len(REC_COLUMNS), 1))
_NO_STREAMS = np.zeros((0, 4), dtype=np.uint64)
try:  # numba's own key of a value's type (what its dispatcher computes, in C)
    from numba._dispatcher import compute_fingerprint as _fingerprint
except ImportError:  # pragma: no cover (another numba: every call dispatches)
    _fingerprint = None
_RESOLVED: dict[tuple, object] = {}  # (kernel, the caller-given values' type key) -> that overload's entry point


def _call(kernel, key, args: tuple):  # noqa: ANN001, ANN202
    """``kernel(*args)`` through the overload resolved for ``key`` (the types of the values in ``args``
    a caller gives; the rest are of one type by construction): numba's type dispatch of named tuples
    is a good part of a small call's cost."""
    k = None
    if _fingerprint is not None:
        try:
            k = (kernel, _fingerprint(key))
        except (TypeError, ValueError, NotImplementedError):
            k = None
    call = _RESOLVED.get(k) if k is not None else None
    if call is not None:
        return call(*args)
    out = kernel(*args)
    if k is not None:
        _RESOLVED[k] = kernel.get_overload(tuple(kernel.typeof_pyval(a) for a in args))
    return out


def advance(cm: CompiledModel, x: NDArray[np.float64], wob_n: float, n_chunks: int, *,
            mode: int = HELD, cc: CtrlCoeffs | None = None, ctrl: NDArray[np.float64] | None = None,
            normals: NDArray[np.float64] | None = None, streams: NDArray[np.uint64] | None = None,
            sqdt: float | None = None, w_bound: float = math.inf,
            rec0: int = 0, i_win: int = 0, wmax: NDArray[np.float64] | None = None,
            wmin: NDArray[np.float64] | None = None, blow: NDArray[np.int64] | None = None,
            rec: NDArray[np.float64] | None = None) -> None:
    """Advance ``x`` (S, R) in place by ``n_chunks`` chunks of ``cm.n_sub`` steps.

    ``ctrl`` (4 + D, R) is the drive's memory (previous top speed, torque applied over the previous
    period, has-previous flag, held torque, then :data:`SAMPLED`'s delay line of D commands: the
    command of sample k is applied over period k + D, the line starting full of the first
    command; :func:`ctrl_rows`): for :data:`HELD` set ``ctrl[3]`` to the torques to hold. The Wiener
    increments are ``sqdt`` (default sqrt(dt)) times standard normals, either drawn in the step
    from ``streams`` (R, 4) uint64 rows (seed, g, r, position) of :mod:`.normals` (the
    positions are advanced by the steps taken), or given as ``normals`` (R, >= n_chunks * n_sub)
    in draw order; neither for a deterministic run.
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
    if normals is not None and streams is not None:
        raise ValueError("give normals or streams, not both")
    if not (x.flags.c_contiguous and ctrl.flags.c_contiguous):
        raise ValueError("advance needs C-contiguous x (S, R) and ctrl (4, R) arrays (it updates them in place)")
    # (read-only: a strided or other-dtype normals array is copied once rather than compiled for)
    z = np.zeros((R, 0)) if normals is None else np.ascontiguousarray(normals, dtype=np.float64)
    st = _NO_STREAMS if streams is None else streams
    cc = _NO_CTRL if cc is None else cc
    r = _NO_REC if rec is None else rec
    _call(_advance, (x, ctrl, z, st, wmax, wmin, blow, r, tuple(cc)),
          (cm.kernel, Drive(int(mode), cc, float(wob_n * cm.model.bit_radius_m)),
           Schedule(int(n_chunks), int(i_win), math.sqrt(cm.coeffs.dt) if sqdt is None else float(sqdt), float(w_bound),
                    False), LaneArrays(x, ctrl, z, st, wmax, wmin, blow), int(rec0), r))


def to_blocks(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """(rows, R) -> (ceil(R / L), rows L) in the step's block order, a partial block padded with the last column."""
    rows, R = a.shape
    nblk = -(-R // L)
    pad = np.concatenate([a, np.repeat(a[:, -1:], nblk * L - R, axis=1)], axis=1)
    return np.ascontiguousarray(pad.reshape(rows, nblk, L).transpose(1, 0, 2).reshape(nblk, rows * L))


def from_blocks(b: NDArray[np.float64], rows: int, R: int) -> NDArray[np.float64]:
    """The inverse of :func:`to_blocks`: (rows, R)."""
    nblk = b.shape[0]
    return b.reshape(nblk, rows, L).transpose(1, 0, 2).reshape(rows, nblk * L)[:, :R].copy()


def held_runner(cm: CompiledModel, xb: NDArray[np.float64], wob_n: float, *, ctrlb: NDArray[np.float64],
                normals: NDArray[np.float64] | None, streams: NDArray[np.uint64] | None, w_bound: float, i_win: int,
                wmax: NDArray[np.float64], wmin: NDArray[np.float64], blow: NDArray[np.int64]):  # noqa: ANN201
    """``go(rec0, rec=None)``: advance the blocked state ``xb`` (:func:`to_blocks`) by one chunk holding
    the torques in ``ctrlb``'s row 3, its arguments bound once.

    The plug-in loop calls it every control period, where :func:`advance`'s argument handling and
    the copies between (S, R) and the step's blocks would be a good part of the cost.
    """
    R = wmax.size
    model, drive = cm.kernel, Drive(HELD, _NO_CTRL, float(wob_n * cm.model.bit_radius_m))
    sched = Schedule(1, int(i_win), math.sqrt(cm.coeffs.dt), float(w_bound), True)
    lanes = LaneArrays(xb, ctrlb, np.zeros((R, 0)) if normals is None else normals,
                       _NO_STREAMS if streams is None else streams, wmax, wmin, blow)
    compiled = []  # the overload the first call resolved: later calls skip numba's type dispatch

    def go(rec0: int, rec: NDArray[np.float64] | None = None) -> None:
        r = _NO_REC if rec is None else rec
        if compiled and r.flags.c_contiguous and r.ndim == 3 and r.dtype == np.float64:
            compiled[0](model, drive, sched, lanes, int(rec0), r)
            return
        full = (model, drive, sched, lanes, int(rec0), r)
        _advance(*full)
        if not compiled:
            compiled.append(_advance.get_overload(tuple(_advance.typeof_pyval(a) for a in full)))

    return go


def drift(cm: CompiledModel, x: NDArray[np.float64], wob_n: float, *, torque: float | None = None,
          cc: CtrlCoeffs | None = None) -> NDArray[np.float64]:
    """Deterministic right-hand side dx/dt of one state (S,): held ``torque`` or the continuous PI ``cc``."""
    xs = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(-1))
    mode = HELD if torque is not None else CONTINUOUS
    held = np.array([0.0 if torque is None else float(torque)])
    cc = _NO_CTRL if cc is None else cc
    return _call(_drift_full, (xs, tuple(cc)),
                 (cm.kernel, Drive(mode, cc, float(wob_n * cm.model.bit_radius_m)), xs, held))


def ctrl_rows(cfg: TwinConfig) -> int:
    """Rows of the drive memory ``ctrl`` that :func:`advance` needs for ``cfg``: 4 plus the command delay line."""
    return 4 + (cfg.controller.delay_periods if cfg.controller.sampled else 0)


def controller_coeffs(cfg: TwinConfig, omega_set: float | None = None) -> CtrlCoeffs:
    """The PI coefficients of ``cfg``'s controller (at ``omega_set`` [rad/s], default the set speed)."""
    return ctrl_coeffs(cfg.controller, cfg.omega_set if omega_set is None else omega_set, cfg.string.pipe_impedance)
