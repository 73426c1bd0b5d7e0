"""Gain tuning over a severity map: fewer severe points first, then lower severity.

:func:`tune` searches the controller's gains (KP [N m s/rad], KI [N m/rad]) in log10 space,
within bounds, with a derivative-free optimiser from scipy (bounded Nelder-Mead, Powell, or
seeded differential evolution). Each evaluation is one map (:func:`drill_twin.maps.compute_point`
on every grid point, the map's own seeds: realization r at point g draws from
the counter-based stream (seed, g, r) whatever the gains), so two gain sets are compared on the same
grid and the same draws. The objective, lexicographic:

1. the share of grid points whose map value (p95 severity when stochastic, else the
   deterministic severity) exceeds 0.8 (points that blew up count as severe),
2. then the mean map value (over the points that did not blow up).

The starting gains are evaluated first and the best evaluation is returned, so the result
is never worse than the start on the same grid and seeds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ..config import TwinConfig
from ..core.severity import SEVERE
from ..errors import ConfigError
from . import MapSpec, assemble, compute_point
from .executors import run_tasks

__all__ = ["Score", "Evaluation", "TuneResult", "score_map", "evaluate", "tune", "METHODS", "GAINS"]

METHODS = ("nelder-mead", "powell", "de")
GAINS = ("kp", "ki")
MEAN_CAP = 5.0  # severities above this count as 5 in the tie-break (keeps the share first)


@dataclass(frozen=True, order=True)
class Score:
    """Lexicographic objective: (share of severe points, mean map value); smaller is better."""

    share_severe: float
    mean_severity: float

    def scalar(self, n_points: int) -> float:
        """share + mean / (2 n MEAN_CAP): one severe point fewer always outweighs any mean change."""
        m = min(self.mean_severity, MEAN_CAP) if math.isfinite(self.mean_severity) else MEAN_CAP
        return self.share_severe + m / (2.0 * n_points * MEAN_CAP)


@dataclass(frozen=True)
class Evaluation:
    index: int
    gains: tuple[float, float]  # (kp, ki)
    score: Score
    values: NDArray[np.float64]  # the map value over (rpm, wob)
    wall_s: float


@dataclass(frozen=True)
class TuneResult:
    start: Evaluation
    best: Evaluation
    history: tuple[Evaluation, ...]
    method: str
    bounds: tuple[tuple[float, float], tuple[float, float]]
    spec: MapSpec
    notes: tuple[str, ...] = field(default=())

    @property
    def improved(self) -> bool:
        return self.best.score < self.start.score


def score_map(values: NDArray[np.float64]) -> Score:
    """:class:`Score` of a map's values (NaN = blew up: severe, left out of the mean)."""
    v = np.asarray(values, dtype=float).ravel()
    fin = np.isfinite(v)
    share = float(np.count_nonzero(~fin | (np.where(fin, v, 0.0) > SEVERE)) / v.size)
    mean = float(v[fin].mean()) if fin.any() else math.inf
    return Score(share, mean)


def with_gains(base: TwinConfig, kp: float, ki: float) -> TwinConfig:
    """``base`` with its controller's KP [N m s/rad] and KI [N m/rad] replaced."""
    return replace(base, controller=replace(base.controller, kp=float(kp), ki=float(ki)))


def evaluate(spec: MapSpec, base: TwinConfig, kp: float, ki: float, *, workers: int = 1,
             scheduler: str | None = None) -> tuple[Score, NDArray[np.float64]]:
    """(score, map values) of gains (kp, ki) on every point of ``spec``'s grid, with its seeds."""
    cfg = with_gains(base, kp, ki)
    pts = list(run_tasks(compute_point, [(spec, g, cfg) for g in range(spec.n_points)], workers=workers,
                         scheduler=scheduler))
    res = assemble(spec, pts)
    vals = np.asarray(res.map_value(), dtype=float)
    return score_map(vals), vals


def _gain(z: float) -> float:
    """10^z rounded to 12 significant digits (the start maps back onto itself exactly)."""
    return float(f"{10.0 ** float(z):.12g}")


def default_bounds(start: float, decades: float = 1.0) -> tuple[float, float]:
    return start / 10.0**decades, start * 10.0**decades


def tune(spec: MapSpec, *, start: tuple[float, float] | None = None,
         bounds: tuple[tuple[float, float], tuple[float, float]] | None = None, method: str = "nelder-mead",
         max_evals: int = 40, seed: int = 0, workers: int = 1, scheduler: str | None = None,
         on_eval: Callable[[Evaluation], None] | None = None) -> TuneResult:
    """Search (KP, KI) for ``spec``'s controller on ``spec``'s grid (see the module docstring).

    ``start``: the starting gains (default: the controller's configured gains); ``bounds``:
    ((kp_lo, kp_hi), (ki_lo, ki_hi)), default one decade either side of the start;
    ``max_evals``: maps to compute at most (the start included); ``seed``: the optimiser's
    (differential evolution), not the map's.
    """
    from scipy.optimize import differential_evolution, minimize

    if method not in METHODS:
        raise ConfigError(f"unknown tuning method '{method}': choose one of {', '.join(METHODS)}")
    if not isinstance(max_evals, int) or max_evals < 1:
        raise ConfigError(f"max evaluations must be an integer >= 1, got {max_evals!r}")
    base = spec.base_config()
    if start is None:
        start = (base.controller.kp, base.controller.ki)
    kp0, ki0 = (float(v) for v in start)
    for name, v in zip(GAINS, (kp0, ki0)):
        if not (v > 0 and math.isfinite(v)):
            raise ConfigError(f"the starting {name.upper()} must be > 0 and finite to search in log space, got {v:g}")
    if bounds is None:
        bounds = (default_bounds(kp0), default_bounds(ki0))
    for name, (lo, hi), v in zip(GAINS, bounds, (kp0, ki0)):
        if not (0 < lo < hi and math.isfinite(hi)):
            raise ConfigError(f"{name.upper()} bounds [{lo:g}, {hi:g}] must satisfy 0 < low < high (finite)")
        if not lo <= v <= hi:
            raise ConfigError(f"the starting {name.upper()} = {v:g} is outside its bounds [{lo:g}, {hi:g}]")
    lb = np.log10([bounds[0][0], bounds[1][0]])
    ub = np.log10([bounds[0][1], bounds[1][1]])
    x0 = np.log10([kp0, ki0])

    history: list[Evaluation] = []
    cache: dict[tuple[float, float], Evaluation] = {}
    n = spec.n_points

    class _Budget(Exception):
        pass

    def run(kp: float, ki: float) -> Evaluation:
        key = (kp, ki)
        if key in cache:
            return cache[key]
        if len(history) >= max_evals:
            raise _Budget
        t0 = time.perf_counter()
        sc, vals = evaluate(spec, base, kp, ki, workers=workers, scheduler=scheduler)
        ev = Evaluation(len(history), (kp, ki), sc, vals, time.perf_counter() - t0)
        history.append(ev)
        cache[key] = ev
        if on_eval is not None:
            on_eval(ev)
        return ev

    def f(z: Sequence[float]) -> float:
        zc = np.clip(np.asarray(z, dtype=float), lb, ub)
        return run(_gain(zc[0]), _gain(zc[1])).score.scalar(n)

    first = run(kp0, ki0)
    notes: list[str] = []
    try:
        if method == "de":
            pop = 5  # 10 candidates per generation for 2 gains
            differential_evolution(f, list(zip(lb, ub)), x0=x0, seed=seed, popsize=pop, polish=False, tol=0.0,
                                   maxiter=max(1, max_evals // (2 * pop)), init="sobol")
        else:
            opts = {"maxfev": max_evals, "xatol": 1e-3, "fatol": 0.0} if method == "nelder-mead" else \
                {"maxfev": max_evals, "xtol": 1e-3, "ftol": 0.0}
            if method == "nelder-mead":  # a first simplex that spans a good part of the box
                step = 0.25 * (ub - lb)
                sim = np.array([x0, x0 + [step[0], 0.0], x0 + [0.0, step[1]]])
                for k in (1, 2):  # reflect into the box
                    sim[k] = np.where(sim[k] > ub, x0 - (sim[k] - x0), sim[k])
                opts["initial_simplex"] = sim
            minimize(f, x0, method="Nelder-Mead" if method == "nelder-mead" else "Powell",
                     bounds=list(zip(lb, ub)), options=opts)
    except _Budget:
        notes.append(f"stopped at the evaluation budget ({max_evals} maps)")
    best = min(history, key=lambda e: (e.score, e.index))
    return TuneResult(start=first, best=best, history=tuple(history), method=method, bounds=bounds, spec=spec,
                      notes=tuple(notes))


def params_yaml(res: TuneResult, controller: str) -> str:
    """A ROS-style params file with the tuned gains (``--config`` / ``--params-file``)."""
    from ..core.plugin import base_strategy, is_plugin

    strat = base_strategy(controller)
    kp, ki = res.best.gains
    sp = res.spec
    lines = [
        f"# drill-twin tune: {controller}, {res.method}, {len(res.history)} maps",
        f"# grid rpm {sp.rpm[0]:g}..{sp.rpm[-1]:g} ({len(sp.rpm)}), WOB {sp.wob_kn[0]:g}..{sp.wob_kn[-1]:g} kN "
        f"({len(sp.wob_kn)}), {sp.stochastic_label or 'deterministic'}"
        + (f", {sp.realizations} realizations, p{sp.percentile:g}" if sp.stochastic is not None else "")
        + f", {sp.duration_s:g} s runs, window {sp.window_s:g} s, seed {sp.seed}",
        f"# start KP {res.start.gains[0]:.6g} KI {res.start.gains[1]:.6g}: severe share "
        f"{res.start.score.share_severe:.4f}, mean severity {res.start.score.mean_severity:.4f}",
        f"# tuned KP {kp:.6g} KI {ki:.6g}: severe share {res.best.score.share_severe:.4f}, "
        f"mean severity {res.best.score.mean_severity:.4f}",
    ]
    if is_plugin(controller):
        lines.append(f"# the plug-in reads cfg.controller.kp/ki, which come from {strat}.kp/{strat}.ki")
    lines += ["/**:", "  ros__parameters:", f"    strategy: {strat}", f"    {strat}.kp: {kp!r}", f"    {strat}.ki: {ki!r}"]
    return "\n".join(lines) + "\n"


def write_outputs(res: TuneResult, out_dir, controller: str) -> list[str]:  # noqa: ANN001
    """params.yaml, history.csv, maps.csv and before_after.png in ``out_dir``; returns the names."""
    from pathlib import Path

    out = Path(out_dir)
    (out / "params.yaml").write_text(params_yaml(res, controller))
    with open(out / "history.csv", "w") as fh:
        fh.write("eval,kp,ki,share_severe,mean_severity,wall_s,best_so_far\n")
        best = None
        for ev in res.history:
            if best is None or ev.score < best.score:
                best = ev
            fh.write(f"{ev.index},{ev.gains[0]!r},{ev.gains[1]!r},{ev.score.share_severe!r},"
                     f"{ev.score.mean_severity!r},{ev.wall_s:.3f},{best.index}\n")
    sp = res.spec
    with open(out / "maps.csv", "w") as fh:
        fh.write("rpm,wob_kn,severity_start,severity_tuned\n")
        for i, r in enumerate(sp.rpm):
            for j, w in enumerate(sp.wob_kn):
                fh.write(f"{r:g},{w:g},{float(res.start.values[i, j])!r},{float(res.best.values[i, j])!r}\n")
    files = ["params.yaml", "history.csv", "maps.csv"]
    try:
        _figure(res, out / "before_after.png")
        files.append("before_after.png")
    except ImportError:  # pragma: no cover - matplotlib is a pinned dependency
        pass
    return files


def _figure(res: TuneResult, path) -> None:  # noqa: ANN001
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sp = res.spec
    label = f"p{sp.percentile:g} severity" if sp.stochastic is not None else "severity"
    vmax = float(np.nanmax([np.nanmax(res.start.values), np.nanmax(res.best.values), 1.5]))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True, constrained_layout=True)
    rpm, wob = np.array(sp.rpm), np.array(sp.wob_kn)
    for ax, ev, title in ((axes[0], res.start, "start"), (axes[1], res.best, "tuned")):
        im = ax.pcolormesh(wob, rpm, ev.values, shading="nearest", vmin=0.0, vmax=vmax, cmap="viridis")
        if wob.size > 1 and rpm.size > 1 and np.isfinite(ev.values).any():
            cs = ax.contour(wob, rpm, ev.values, levels=[0.8], colors="w", linewidths=1.5)
            ax.clabel(cs, fmt="%.1f")
        ax.set_title(f"{title}: KP {ev.gains[0]:.4g}, KI {ev.gains[1]:.4g}\nsevere share "
                     f"{ev.score.share_severe:.2f}, mean {ev.score.mean_severity:.3f}")
        ax.set_xlabel("WOB [kN]")
    axes[0].set_ylabel("top speed [rpm]")
    fig.colorbar(im, ax=axes, label=label)
    fig.savefig(path, dpi=110)
    plt.close(fig)
