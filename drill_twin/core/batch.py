"""Runs of the one step (:mod:`.step`) over time, for one realization or many.

:func:`run` is the driver every offline path uses: :func:`~drill_twin.core.simulate.simulate`
(R = 1, with recording) and the Monte Carlo (:func:`run_batch`, R realizations, running
extrema only). Each realization's normals come from its stream in exactly the order
:class:`~drill_twin.core.plant.SteppedTwin` draws them (one ``standard_normal()`` for the H
burn-in, then the step's normals in draw order): counter-based streams
(:class:`~drill_twin.core.normals.NormalStream`) are drawn by the step itself, other generators
(numpy's) ``time_chunk_s`` at a time here, so memory stays bounded and realization r gives the
same answer alone or in any batch.

A realization whose state stops being finite, or whose node speed exceeds 100x the set speed,
is flagged with the record index at which it was found (``blowup_index``); its extrema are
not to be used.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Sequence

import numpy as np
from numpy.typing import NDArray

from ..config import TwinConfig
from ..errors import ConfigError
from .bitrock import burn_in_h
from .normals import NormalStream
from .plant import make_dynamics
from .severity import severity_from_extrema
from .simd import LANES
from .step import (CONTINUOUS, HELD, REC_COLUMNS, SAMPLED, CompiledModel, advance, compile_twin, controller_coeffs,
                   ctrl_rows, from_blocks, held_runner, speed_bound, to_blocks)

if TYPE_CHECKING:
    from .plugin import PluginLaw

__all__ = [
    "BatchResult",
    "RunResult",
    "run",
    "run_batch",
    "deterministic_run",
    "realization_rng",
    "window_start_index",
    "drive_mode",
]


def realization_rng(seed: int, grid_index: int, realization: int) -> NormalStream:
    """The random stream of realization ``r`` at grid point ``g``: :class:`~drill_twin.core.normals.NormalStream`.

    Counter-based (normal j is a function of (seed, g, r, j) alone), so it is independent of
    scheduling (worker count, cluster, resume, block, lane): every path gives the same answer
    for the same seed, and the compiled step draws the normals itself.
    """
    return NormalStream(int(seed), int(grid_index), int(realization))


def window_start_index(n_records: int, period_s: float, window_s: float) -> int:
    """First record index (0..n_records) inside the severity window.

    Records are taken at t_i = i * period_s (i = 0 is the initial state), and
    :func:`drill_twin.core.severity.severity` keeps t_i >= t_last - window_s - 1e-9.
    """
    t = np.arange(n_records + 1) * period_s
    return int(np.argmax(t >= t[-1] - window_s - 1e-9))


def drive_mode(cfg: TwinConfig, record_period_s: float = 0.01) -> tuple[int, float]:
    """(step mode, chunk period [s]) of ``cfg``'s controller: sampled at its period, else continuous."""
    c = cfg.controller
    return (SAMPLED, c.control_period_s) if c.sampled else (CONTINUOUS, record_period_s)


@dataclass(frozen=True)
class RunResult:
    """What :func:`run` returns: final state, extrema, blow-up indices, records (or None)."""

    x: NDArray[np.float64]  # (S, R)
    w_max: NDArray[np.float64]
    w_min: NDArray[np.float64]
    blowup_index: NDArray[np.int64]
    records: NDArray[np.float64] | None  # (n_rec + 1, len(REC_COLUMNS), R)
    period_s: float
    compiled: CompiledModel


def run(cfg: TwinConfig, duration_s: float, x0: NDArray[np.float64], rngs: Sequence[NormalStream | np.random.Generator] | None, *,
        window_s: float = 60.0, record_period_s: float = 0.01, burn_in: bool = True, time_chunk_s: float = 10.0,
        record: bool = False, law: "PluginLaw | None" = None) -> RunResult:
    """Run ``len(rngs)`` realizations of ``cfg`` (one deterministic run when ``rngs`` is None).

    Realization by realization this is ``simulate(cfg, duration_s, x0=x0, rng=rngs[r])``: H is
    burned in from ``rngs[r]`` first (when stochastic, ``burn_in`` and x0's H is 0), then the
    step consumes ``n_sub`` normals per chunk. ``x0`` is one state (S,) shared by all, or (S, R).

    ``law`` (a :class:`~drill_twin.core.plugin.PluginLaw` for R realizations) replaces the
    built-in PI: it is called at every control period of ``cfg`` (which must be sampled) and
    the step holds its torques (mode HELD) over the period.
    """
    if law is not None:
        if not cfg.controller.sampled:
            raise ValueError("a plug-in law needs a sampled controller (control_period_s > 0)")
        if cfg.controller.delay_periods:
            raise ConfigError("a command delay (command_delay_periods) is not offered for plug-in laws yet: "
                              "delay the command inside the law, or use a built-in controller")
        mode, period = HELD, cfg.controller.control_period_s
    else:
        mode, period = drive_mode(cfg, record_period_s)
    cm = compile_twin(cfg, period)
    lay = cm.layout
    S = lay.size
    stochastic = cfg.stochastic is not None
    if not stochastic and rngs is not None:
        raise ValueError("rngs given for a deterministic configuration")
    if stochastic and rngs is None:
        raise ValueError("a stochastic configuration needs one random stream per realization")
    R = 1 if rngs is None else len(rngs)
    x0 = np.asarray(x0, dtype=float)
    x = np.empty((S, R))
    x[:] = x0.reshape(S, -1) if x0.ndim == 1 else x0
    if stochastic and burn_in:
        for r, g in enumerate(rngs):  # SteppedTwin: burn in only when H is exactly 0
            if x[lay.h, r] == 0.0:
                x[lay.h, r] = burn_in_h(g, cfg.omega_set, cfg.stochastic)
    n_rec = int(round(duration_s / cm.period_s))
    i_win = window_start_index(n_rec, cm.period_s, window_s)
    if i_win == 0:
        wmax = x[lay.bit_w].copy()
        wmin = x[lay.bit_w].copy()
    else:
        wmax = np.full(R, -np.inf)
        wmin = np.full(R, np.inf)
    blow = np.full(R, -1, dtype=np.int64)
    ctrl = np.zeros((4 if law is not None else ctrl_rows(cfg), R))  # + SAMPLED's command delay line
    cc = controller_coeffs(cfg)
    rec = np.zeros((n_rec + 1, len(REC_COLUMNS), R)) if record else None
    chunk_records = max(1, int(round(time_chunk_s / cm.period_s)))
    counters = stochastic and all(isinstance(g, NormalStream) for g in rngs)
    streams = np.array([g.words() for g in rngs], dtype=np.uint64).reshape(-1, 4) if counters else None
    # other generators (numpy's): their normals are drawn here, per realization, and handed to the step
    buf = np.zeros((R, chunk_records * cm.n_sub)) if stochastic and not counters else None
    w_bound = speed_bound(cfg.omega_set)
    done = 0
    if law is not None:
        _run_law(cm, cfg, law, x, rngs, buf, streams, n_rec, chunk_records, ctrl, w_bound, i_win, wmax, wmin, blow,
                 rec)
        _store_positions(rngs, streams)
        return RunResult(x=x, w_max=wmax, w_min=wmin, blowup_index=blow, records=rec, period_s=cm.period_s,
                         compiled=cm)
    while done < n_rec:
        m = min(chunk_records, n_rec - done)
        steps = m * cm.n_sub
        normals = None
        if buf is not None:
            for r, g in enumerate(rngs):
                g.standard_normal(out=buf[r, :steps])
            normals = buf
        advance(cm, x, cfg.wob_n, m, mode=mode, cc=cc, ctrl=ctrl, normals=normals, streams=streams, w_bound=w_bound,
                rec0=done, i_win=i_win, wmax=wmax, wmin=wmin, blow=blow,
                rec=None if rec is None else rec[done: done + m + 1])
        done += m
    _store_positions(rngs, streams)
    return RunResult(x=x, w_max=wmax, w_min=wmin, blowup_index=blow, records=rec, period_s=cm.period_s, compiled=cm)


def _store_positions(rngs, streams) -> None:  # noqa: ANN001
    """Hand the step's stream positions back to the NormalStreams (a caller may draw on)."""
    if streams is not None:
        for g, row in zip(rngs, streams):
            g.position = int(row[3])


def _run_law(cm, cfg, law, x, rngs, buf, streams, n_rec, chunk_records, ctrl, w_bound, i_win, wmax,  # noqa: ANN001
             wmin, blow, rec):
    """:func:`run`'s loop under a plug-in law: one call of the law, then one held control period."""
    R = x.shape[1]
    n_sub = cm.n_sub
    top = cm.layout.top_w
    zp = np.zeros((R, n_sub)) if buf is not None else None
    period = cm.period_s
    S = x.shape[0]
    xb, cb = to_blocks(x), to_blocks(ctrl)  # the step's block order, kept between the law's calls
    nblk = xb.shape[0]
    w_top = xb[:, top * LANES:(top + 1) * LANES]  # views: (blocks, lanes)
    held = cb[:, 3 * LANES:4 * LANES]
    u_pad = np.empty(nblk * LANES)
    go = held_runner(cm, xb, cfg.wob_n, ctrlb=cb, normals=zp, streams=streams, w_bound=w_bound, i_win=i_win,
                     wmax=wmax, wmin=wmin, blow=blow)
    done = 0
    with np.errstate(all="ignore"):
        while done < n_rec:
            m = min(chunk_records, n_rec - done)
            if buf is not None:
                for r, g in enumerate(rngs):
                    g.standard_normal(out=buf[r, :m * n_sub])
            for c in range(m):
                i = done + c
                valid = blow < 0 if blow.max() >= 0 else None  # (None: nothing blew up, the common case)
                u_pad[:R] = law.call_valid(w_top.reshape(-1)[:R], held.reshape(-1)[:R], i * period, valid)
                if R < u_pad.size:
                    u_pad[R:] = u_pad[R - 1]  # padding lanes repeat the last realization, as their state does
                held[...] = u_pad.reshape(nblk, LANES)
                if zp is not None:
                    zp[:] = buf[:, c * n_sub:(c + 1) * n_sub]
                go(i, None if rec is None else rec[i: i + 2])
            done += m
    x[...] = from_blocks(xb, S, R)
    ctrl[...] = from_blocks(cb, 4, R)


@dataclass(frozen=True)
class BatchResult:
    """Outcome of R realizations at one operating point.

    ``severity`` (R,) is NaN where ``blowup_index`` >= 0 (record index at which the state
    was found non-finite or beyond the speed bound; t = index * period_s). ``x_final`` (S, R).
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
              rngs: Sequence[NormalStream | np.random.Generator] | None, *, window_s: float = 60.0,
              record_period_s: float = 0.01, burn_in: bool = True, time_chunk_s: float = 10.0,
              law: "PluginLaw | None" = None) -> BatchResult:
    """Severity of ``len(rngs)`` realizations (or one deterministic run when ``rngs`` is None); see :func:`run`."""
    res = run(cfg, duration_s, x0, rngs, window_s=window_s, record_period_s=record_period_s, burn_in=burn_in,
              time_chunk_s=time_chunk_s, law=law)
    sev = np.asarray(severity_from_extrema(res.w_max, res.w_min, cfg.omega_set), dtype=float)
    sev[res.blowup_index >= 0] = np.nan
    return BatchResult(severity=sev, w_max=res.w_max, w_min=res.w_min, blowup_index=res.blowup_index,
                       x_final=res.x, period_s=res.period_s)


def deterministic_run(cfg: TwinConfig, duration_s: float, *, window_s: float = 60.0,
                      record_period_s: float = 0.01, x0: NDArray[np.float64] | None = None,
                      law: "PluginLaw | None" = None) -> BatchResult:
    """The deterministic spin-up run (from rest unless ``x0``) of ``cfg`` without noise (``law``: see :func:`run`)."""
    det = replace(cfg, stochastic=None)
    if x0 is None:
        x0 = make_dynamics(det).rest_state()
    return run_batch(det, duration_s, x0, None, window_s=window_s, record_period_s=record_period_s, law=law)

