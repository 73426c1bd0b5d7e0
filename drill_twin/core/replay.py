"""Replay a logged top-drive speed through the twin: node 0 as a prescribed motion.

A rig's surface log holds the top drive's speed. Replaying it drives node 0 of the string
along that speed instead of through a controller: the one compiled step
(:mod:`~drill_twin.core.step`) in its :data:`~drill_twin.core.step.PRESCRIBED` mode, where
node 0's acceleration is held over each chunk. The logged speed is sampled on a grid of
chunks (``n_sub`` steps of ``dt_s``, about the log's own sample period) by linear
interpolation, and each chunk's acceleration is the slope between two grid points, so node 0
passes exactly through the interpolated speed at every step (speed linear in time inside a
chunk, its angle integrated exactly by Heun). The rest of the string, the bit-rock law and
the coupled process are the twin's, unchanged. The recorded top torque is the drive torque
that motion takes, ``Ir (a - (A x)_top)`` with ``a`` the slope of the speed at the sample,
what a drive's torque signal would show.

Several replays run side by side as lanes of one call (each its own start state and speed
profile, one WOB for all): the output-error fit of :mod:`~drill_twin.calibration.identify`
uses that for its segments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..config import TwinConfig
from ..errors import ConfigError
from .bitrock import burn_in_h
from .integrator import blowup_error
from .normals import NormalStream, stream_for
from .simulate import SimResult
from .step import _NO_CTRL, _NO_REC, _NO_STREAMS, PRESCRIBED, REC_COLUMNS, CompiledModel, Drive, LaneArrays, Schedule, \
    _advance, compile_twin, speed_bound, substeps
from .string import StringModel

__all__ = ["TopSpeedGrid", "ReplayValidation", "top_speed_grid", "replay_start_state", "replay_lanes",
           "replay_top_speed", "validate_replay", "validation_text"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TopSpeedGrid:
    """A logged top speed on the replay's chunk grid: ``t_s`` [s] from the log's first sample,
    ``w_rad_s`` [rad/s] at those times (linear interpolation), ``period_s`` the chunk [s]."""

    t_s: FloatArray
    w_rad_s: FloatArray
    period_s: float

    @property
    def accelerations(self) -> FloatArray:
        """Node 0's acceleration over each chunk [rad/s^2] (``len(t_s) - 1`` of them)."""
        return np.diff(self.w_rad_s, axis=0) / self.period_s


def top_speed_grid(t_s: FloatArray, w_top_rad_s: FloatArray, dt_s: float, *, period_s: float | None = None,
                   duration_s: float | None = None) -> TopSpeedGrid:
    """Sample the logged top speed (``t_s`` [s] increasing, ``w_top_rad_s`` [rad/s]) on the chunk grid.

    The chunk is ``n_sub`` steps of ``dt_s`` with ``n_sub = round(period_s / dt_s)`` (at least
    1; ``period_s`` defaults to the log's median sample spacing); the grid runs from the log's
    first sample for ``duration_s`` (default: the whole log).
    """
    t = np.asarray(t_s, float)
    w = np.asarray(w_top_rad_s, float)
    if t.ndim != 1 or t.shape != w.shape or t.size < 2:
        raise ConfigError(f"a top-speed log needs matching time and speed arrays of at least 2 samples, got "
                          f"{t.shape} and {w.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(w))):
        raise ConfigError("the top-speed log holds NaN/inf samples; drop them before replaying it")
    if np.any(np.diff(t) <= 0):
        raise ConfigError("the top-speed log's time stamps must increase strictly")
    span = float(t[-1] - t[0])
    dur = span if duration_s is None else float(duration_s)
    if not (0 < dur <= span * (1 + 1e-9)):
        raise ConfigError(f"replay duration {dur:g} s must be positive and within the log's {span:g} s")
    p = float(np.median(np.diff(t))) if period_s is None else float(period_s)
    n_sub = substeps(p, dt_s)
    period = n_sub * float(dt_s)
    n = int(math.floor(dur / period + 1e-9))
    if n < 1:
        raise ConfigError(f"the top-speed log ({dur:g} s) is shorter than one replay chunk ({period:g} s)")
    tg = np.arange(n + 1) * period
    return TopSpeedGrid(t_s=tg, w_rad_s=np.interp(t[0] + tg, t, w), period_s=period)


def replay_start_state(model: StringModel, w_top_rad_s: float, w_bit_rad_s: float, tob_nm: float,
                       twist_rad: float | None = None) -> FloatArray:
    """A state for a replay's first sample: the string quasi-static, every spring carrying
    ``tob_nm`` (or, with ``twist_rad``, the top-to-bit twist shared in proportion to the
    springs' compliance), node speeds from ``w_top_rad_s`` at the top to ``w_bit_rad_s`` at
    the bit in the same proportion; H, the PI integral and the low-pass at 0."""
    n = model.n
    comp = 1.0 / np.asarray(model.stiffness, float)
    frac = np.concatenate([[0.0], np.cumsum(comp) / comp.sum()])  # 0 at the top, 1 at the bit
    x = np.zeros(2 * n + 3)
    total = float(tob_nm) * comp.sum() if twist_rad is None else float(twist_rad)
    x[:n] = -total * frac
    x[n:2 * n] = w_top_rad_s + (w_bit_rad_s - w_top_rad_s) * frac
    return x


def replay_lanes(cm: CompiledModel, x: FloatArray, w_grid: FloatArray, wob_n: float | FloatArray, *,
                 streams: NDArray[np.uint64] | None = None, w_bound: float = math.inf, record: bool = True,
                 central_torque: bool = True) -> tuple[FloatArray | None, NDArray[np.int64]]:
    """Advance the lanes ``x`` (S, R) in place along prescribed top speeds.

    ``w_grid`` (N + 1,) or (N + 1, R): node 0's speed [rad/s] at the chunk boundaries of
    ``cm`` (chunk ``cm.period_s``); node 0's speed is set to ``w_grid[0]`` first. ``wob_n``
    [N]: one WOB, or one per chunk (N,), for all lanes. ``streams`` (R, 4): the lanes' normal
    streams when ``cm`` is stochastic. Returns (records (N + 1, len(REC_COLUMNS), R) or None,
    blow-up record index per lane, -1 where none). The recorded top torque takes the speed's
    central slope at each record instant (``central_torque``, needs the next grid point); with
    ``central_torque=False`` it is the step's own record, with the ending chunk's held
    acceleration: what the plant node publishes in speed mode, where the next reference is not
    known yet (the two differ by ``Ir (a_next - a) / 2``).
    """
    S, R = x.shape
    wg = np.asarray(w_grid, float)
    if wg.ndim == 1:
        wg = np.repeat(wg[:, None], R, axis=1)
    if wg.shape[1] != R or wg.shape[0] < 2:
        raise ValueError(f"w_grid must be (N + 1,) or (N + 1, {R}) with N >= 1, got {wg.shape}")
    n = wg.shape[0] - 1
    acc = np.diff(wg, axis=0) / cm.period_s
    wob = np.broadcast_to(np.asarray(wob_n, float), (n,))
    x[cm.layout.top_w] = wg[0]
    ctrl = np.zeros((4, R))
    wmax = np.full(R, -np.inf)
    wmin = np.full(R, np.inf)
    blow = np.full(R, -1, dtype=np.int64)
    rec = np.zeros((n + 1, len(REC_COLUMNS), R)) if record else None
    if not x.flags.c_contiguous:
        raise ValueError("replay_lanes needs a C-contiguous x (S, R) (it updates it in place)")
    # one chunk per log sample: what :func:`~drill_twin.core.step.advance` calls, its overload resolved once
    # (numba's type dispatch would otherwise be most of a chunk's cost)
    model = cm.kernel
    wr = np.asarray(wob, float) * cm.model.bit_radius_m
    sched = Schedule(1, 0, math.sqrt(cm.coeffs.dt), float(w_bound), False)
    lanes = LaneArrays(x, ctrl, np.zeros((R, 0)), _NO_STREAMS if streams is None else streams, wmax, wmin, blow)
    drive = None
    call = None
    for k in range(n):
        ctrl[3] = acc[k]
        if drive is None or drive.wr != wr[k]:  # a new Drive only where the WOB changes
            drive = Drive(PRESCRIBED, _NO_CTRL, float(wr[k]))
        full = (model, drive, sched, lanes, k, _NO_REC if rec is None else rec[k:k + 2])
        if call is None:
            _advance(*full)
            call = _advance.get_overload(tuple(_advance.typeof_pyval(a) for a in full))
        else:
            call(*full)
    if rec is not None and central_torque:  # the step records Ir (a - (A x)_top) with the chunk's mean a; take the speed's slope at the
        # record instant instead (central differences: second order in the chunk, where the mean is first order)
        used = np.concatenate([acc[:1], acc], axis=0)
        rec[:, 2, :] += cm.coeffs.ir * (np.gradient(wg, cm.period_s, axis=0) - used)
    return rec, blow


def replay_top_speed(cfg: TwinConfig, t_s: FloatArray, w_top_rad_s: FloatArray, *, w_bit0_rad_s: float | None = None,
                     tob0_nm: float | None = None, wob_n: float | tuple[FloatArray, FloatArray] | None = None,
                     duration_s: float | None = None, window_s: float = 60.0, seed: int | None = None,
                     omega_rad_s: float | None = None) -> SimResult:
    """The twin of ``cfg`` with node 0 driven along a logged top speed (no controller).

    Starts from the log's first state (:func:`replay_start_state`: the logged top speed, the
    bit at ``w_bit0_rad_s`` (default: the top's) with the string carrying ``tob0_nm``
    (default: the law's torque at that speed)) and runs for the log's duration (or
    ``duration_s``), sampled every chunk (about the log's period). ``wob_n``: a constant [N],
    a logged (t_s, WOB [N]) pair interpolated per chunk, or None for ``cfg``'s. A stochastic
    ``cfg`` draws from ``seed`` (default ``cfg.seed``), H burned in at ``omega_rad_s``.
    ``omega_rad_s`` (default: the mean logged top speed) is the nominal speed the result's
    severity divides by. Raises :class:`~drill_twin.errors.BlowUpError` on a blow-up.
    """
    from .bitrock import bit_torque

    grid = top_speed_grid(t_s, w_top_rad_s, cfg.dt_s, duration_s=duration_s)
    cm = compile_twin(cfg, grid.period_s)
    model = cm.model
    omega = float(np.mean(grid.w_rad_s)) if omega_rad_s is None else float(omega_rad_s)
    if not omega > 0:
        raise ConfigError(f"the logged top speed averages {omega:.4g} rad/s; a replay needs the drive turning "
                          "forwards (check the speed's sign and unit)")
    t0 = float(np.asarray(t_s, float)[0])
    if wob_n is None:
        wob = np.full(grid.t_s.size - 1, cfg.wob_n)
    elif isinstance(wob_n, tuple):
        tw, vw = (np.asarray(a, float) for a in wob_n)
        mid = t0 + 0.5 * (grid.t_s[:-1] + grid.t_s[1:])
        wob = np.interp(mid, tw, vw)
    else:
        wob = np.full(grid.t_s.size - 1, float(wob_n))
    wb0 = float(grid.w_rad_s[0] if w_bit0_rad_s is None else w_bit0_rad_s)
    if tob0_nm is None:
        tob0_nm = float(bit_torque(wb0, float(wob[0]), model.bit_radius_m, cfg.bitrock))
    x = replay_start_state(model, float(grid.w_rad_s[0]), wb0, float(tob0_nm)).reshape(-1, 1)
    streams = None
    if cfg.stochastic is not None:
        rng: NormalStream = stream_for(cfg.seed if seed is None else seed)
        x[cm.layout.h, 0] = burn_in_h(rng, omega, cfg.stochastic)
        streams = np.array([rng.words()], dtype=np.uint64)
    bound = speed_bound(max(omega, float(np.max(np.abs(grid.w_rad_s)))))
    rec, blow = replay_lanes(cm, x, grid.w_rad_s, wob, streams=streams, w_bound=bound)
    assert rec is not None
    if blow[0] >= 0:
        raise blowup_error(x[:, 0], cm.layout, bound, t_s=float(blow[0]) * grid.period_s)
    r = rec[:, :, 0]
    return SimResult(t=grid.t_s.copy(), w_bit=r[:, 0].copy(), w_top=r[:, 1].copy(), torque_top=r[:, 2].copy(),
                     tob=r[:, 3].copy(), H=r[:, 4].copy(), x_final=x[:, 0].copy(), omega_set=omega,
                     window_s=min(float(window_s), float(grid.t_s[-1])))


@dataclass(frozen=True)
class ReplayValidation:
    """A log next to the twin replayed along its top speed, over the last ``window_s`` seconds:
    ``rows`` as :func:`~drill_twin.calibration.compare_stats` gives them, ``verdict`` True when
    every row that applies is within its tolerance; ``result`` the replay."""

    result: SimResult
    window_s: float
    log_stats: dict[str, float]
    twin_stats: dict[str, float]
    rows: tuple[tuple[str, str, float, float, str, bool | None], ...]

    @property
    def verdict(self) -> bool:
        return all(r[5] is not False for r in self.rows)

    @property
    def failed(self) -> tuple[str, ...]:
        return tuple(r[1] for r in self.rows if r[5] is False)


def validate_replay(cfg: TwinConfig, t_s: FloatArray, w_top_rad_s: FloatArray, t_bit_s: FloatArray,
                    w_bit_rad_s: FloatArray, *, tob0_nm: float | None = None,
                    wob_n: float | tuple[FloatArray, FloatArray] | None = None, duration_s: float | None = None,
                    window_s: float | None = None, seed: int | None = None) -> ReplayValidation:
    """Replay the logged top speed (``t_s``, ``w_top_rad_s``; time from the log's start [s]) and compare
    the logged bit speed (``t_bit_s``, ``w_bit_rad_s``, same time base) with the twin's over the last
    ``window_s`` (default half the replay, at most 60 s): severity, stick-slip period (spectral peak),
    bit-speed mean and std, time stuck, on the tolerances of ``calibrate --validate``."""
    from ..calibration import bit_speed_stats, compare_stats, sticks

    tb, wb = np.asarray(t_bit_s, float), np.asarray(w_bit_rad_s, float)
    w_bit0 = float(np.interp(float(np.asarray(t_s, float)[0]), tb, wb))
    res = replay_top_speed(cfg, t_s, w_top_rad_s, w_bit0_rad_s=w_bit0, tob0_nm=tob0_nm, wob_n=wob_n,
                           duration_s=duration_s, window_s=60.0, seed=seed)
    end = float(res.t[-1])
    window = min(60.0, end / 2) if window_s is None else float(window_s)
    rel = tb - float(np.asarray(t_s, float)[0])
    m_log = (rel >= end - window - 1e-9) & (rel <= end + 1e-9)
    if m_log.sum() < 16:
        raise ConfigError(f"the log's bit speed has {int(m_log.sum())} samples in the last {window:g} s of the replay: "
                          "too few to compare")
    spacing = float(np.median(np.diff(rel[m_log])))
    if not spacing > 0:
        raise ConfigError(f"the log's bit-speed time stamps repeat (median spacing {spacing:g} s over the last "
                          f"{window:g} s): its sample rate is unknown, so its statistics cannot be compared")
    m_twin = res.t >= end - window - 1e-9
    omega = res.omega_set
    log_stats = bit_speed_stats(wb[m_log], omega, spacing)
    twin_stats = bit_speed_stats(res.w_bit[m_twin], omega, float(res.t[1] - res.t[0]))
    rows = tuple(compare_stats(log_stats, twin_stats, omega * 30 / math.pi, stick_slip=sticks(wb[m_log], omega)))
    return ReplayValidation(result=res, window_s=window, log_stats=log_stats, twin_stats=twin_stats, rows=rows)


def validation_text(v: ReplayValidation, what: str) -> str:
    """The comparison as a table (log, twin, tolerance, mark per row) and a verdict line."""
    lines = [f"validation over the last {v.window_s:.4g} s: {what} against the twin replayed along the logged top "
             "speed",
             f"  {'':40s}{'log':>10s}{'twin':>10s}{'tolerance':>22s}"]
    for _key, label, a, b, tol, ok in v.rows:
        mark = "n/a" if ok is None else ("ok" if ok else "DIFFERS")
        lines.append(f"  {label:40s}{a:10.3f}{b:10.3f}{tol:>22s}  {mark}")
    lines.append(f"  verdict: {'the twin reproduces this log' if v.verdict else 'the twin DIFFERS from this log'}")
    return "\n".join(lines)
