"""Severity-map figures (matplotlib, Agg): the paper's Figs. 15-16 and 17-20.

- :func:`plot_map`: filled map(s) (deterministic, and the stochastic percentile when
  there is one) and, for a stochastic run, a contour plot with the deterministic map
  solid and the stochastic dashed, the 0.8 contour emphasised, field points marked.
- :func:`plot_compare`: two runs overlaid (A solid, B dashed) to show how the 0.8 line moves.

Axes: top speed [rpm] horizontal, WOB [kN] vertical. Grids with one row or column are
drawn as coloured markers (a contour needs at least 2 x 2 points).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..core.severity import SEVERE

if TYPE_CHECKING:  # pragma: no cover - a type only: the maps package imports this module
    from .result import MapResult

__all__ = ["plot_map", "plot_compare", "LEVELS"]

LEVELS = tuple(sorted({0.2, 0.4, 0.6, SEVERE, 1.0, 1.2, 1.4, 1.6, 1.8}))  # SEVERE drawn bold
# the paper's field logs (FIELD_POINTS of drill_twin.maps.spec), labelled
_FIELD = ((120.0, 245.0, "field 245 kN (stick-slip)"), (120.0, 191.0, "field 191 kN"))


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _label(res: "MapResult") -> str:
    s = res.spec_settings
    lab = str(s.get("controller", "?"))
    if res.stochastic:
        lab += f", {s.get('stochastic_label') or 'stochastic'} P{res.percentile:g}"
    return lab


def _field_points(ax, res: "MapResult") -> None:
    for rpm, wob, txt in _FIELD:
        if res.rpm.min() <= rpm <= res.rpm.max() and res.wob_kn.min() <= wob <= res.wob_kn.max():
            ax.plot(rpm, wob, marker="*", ms=12, mec="k", mfc="w", ls="none")
            ax.annotate(txt, (rpm, wob), textcoords="offset points", xytext=(6, 4), fontsize=7)


def _grid_ok(res: "MapResult") -> bool:
    return res.rpm.size >= 2 and res.wob_kn.size >= 2


def _filled(ax, res: "MapResult", z: NDArray[np.float64], title: str, vmax: float):
    X, Y = np.meshgrid(res.rpm, res.wob_kn, indexing="ij")
    if _grid_ok(res) and np.isfinite(z).sum() >= 4:
        levels = np.arange(0.0, max(vmax, 0.1) + 0.1, 0.1)
        cs = ax.contourf(X, Y, np.ma.masked_invalid(z), levels=levels, cmap="viridis", extend="max")
        try:
            c8 = ax.contour(X, Y, np.ma.masked_invalid(z), levels=[SEVERE], colors="w", linewidths=2.0)
            ax.clabel(c8, fmt="%.1f", fontsize=7)
        except (ValueError, TypeError):
            pass
    else:
        cs = ax.scatter(X.ravel(), Y.ravel(), c=z.ravel(), cmap="viridis", vmin=0.0, vmax=max(vmax, 1e-3), s=80)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("top speed [rpm]")
    ax.set_ylabel("WOB [kN]")
    _field_points(ax, res)
    return cs


def _contours(ax, res: "MapResult", z: NDArray[np.float64], style: str, color: str, label: str) -> None:
    if not _grid_ok(res) or np.isfinite(z).sum() < 4:
        return
    X, Y = np.meshgrid(res.rpm, res.wob_kn, indexing="ij")
    zz = np.ma.masked_invalid(z)
    others = [lv for lv in LEVELS if lv != SEVERE]
    try:
        c = ax.contour(X, Y, zz, levels=others, colors=color, linestyles=style, linewidths=0.8)
        ax.clabel(c, fmt="%.1f", fontsize=6)
        c8 = ax.contour(X, Y, zz, levels=[SEVERE], colors=color, linestyles=style, linewidths=2.6)
        ax.clabel(c8, fmt="%.1f", fontsize=8)
    except (ValueError, TypeError):
        return
    ax.plot([], [], color=color, ls=style, lw=2.6, label=f"{label} ({SEVERE:g} bold)")


def _sweep(ax, res: "MapResult", pct: NDArray[np.float64]) -> None:
    """A one-dimensional grid: severity along the axis that varies (or the single point)."""
    if res.wob_kn.size >= res.rpm.size:
        x, det, st, lab, fixed = res.wob_kn, res.det[0], pct[0], "WOB [kN]", f"{res.rpm[0]:g} rpm"
    else:
        x, det, st, lab, fixed = res.rpm, res.det[:, 0], pct[:, 0], "top speed [rpm]", f"{res.wob_kn[0]:g} kN"
    ax.plot(x, det, "o-", color="tab:blue", label="deterministic")
    ax.plot(x, st, "s--", color="tab:red", label=f"stochastic P{res.percentile:g}")
    ax.axhline(SEVERE, color="k", lw=2.0, label=f"{SEVERE:g} (severe)")
    ax.set_xlabel(lab)
    ax.set_ylabel("stick-slip severity [-]")
    ax.set_title(f"{res.spec_settings.get('controller', '?')} at {fixed}", fontsize=9)


def plot_map(res: "MapResult", path: str | os.PathLike) -> None:
    """Write the map figure for one run to ``path`` (PNG)."""
    plt = _plt()
    stoch = res.stochastic
    pct = res.stats()["pct"] if stoch else None
    vals = [res.det] + ([pct] if stoch else [])
    vmax = float(np.nanmax([np.nanmax(v) if np.isfinite(v).any() else 0.0 for v in vals]))
    ncol = 3 if stoch else 1
    fig, axes = plt.subplots(1, ncol, figsize=(5.2 * ncol, 4.4), squeeze=False)
    axes = axes[0]
    ctrl = res.spec_settings.get("controller", "?")
    cs = _filled(axes[0], res, res.det, f"{ctrl}: deterministic severity", vmax)
    if stoch:
        _filled(axes[1], res, pct, f"{_label(res)}", vmax)
        ax = axes[2]
        _contours(ax, res, res.det, "solid", "tab:blue", "deterministic")
        _contours(ax, res, pct, "dashed", "tab:red", f"stochastic P{res.percentile:g}")
        if _grid_ok(res):
            ax.set_xlim(res.rpm.min(), res.rpm.max())
            ax.set_ylim(res.wob_kn.min(), res.wob_kn.max())
            ax.set_xlabel("top speed [rpm]")
            ax.set_ylabel("WOB [kN]")
            ax.set_title(f"{ctrl}: severity contours", fontsize=9)
            _field_points(ax, res)
        else:
            _sweep(ax, res, pct)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper left")
    fig.colorbar(cs, ax=list(axes[:2] if stoch else axes), label="stick-slip severity [-]", shrink=0.9)
    if res.blowups:
        fig.text(0.01, 0.01, f"{len(res.blowups)} blown-up realization(s) excluded", fontsize=7, color="r")
    if not res.done.all():
        fig.suptitle(f"partial map: {int(res.done.sum())}/{res.done.size} points", fontsize=9)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_compare(a: "MapResult", b: "MapResult", path: str | os.PathLike, label_a: str | None = None,
                 label_b: str | None = None) -> None:
    """Overlay the map values (stochastic percentile, else deterministic) of two runs."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    _contours(ax, a, a.map_value(), "solid", "tab:blue", label_a or _label(a))
    _contours(ax, b, b.map_value(), "dashed", "tab:red", label_b or _label(b))
    lo_x = min(a.rpm.min(), b.rpm.min())
    hi_x = max(a.rpm.max(), b.rpm.max())
    lo_y = min(a.wob_kn.min(), b.wob_kn.min())
    hi_y = max(a.wob_kn.max(), b.wob_kn.max())
    if hi_x > lo_x:
        ax.set_xlim(lo_x, hi_x)
    if hi_y > lo_y:
        ax.set_ylim(lo_y, hi_y)
    _field_points(ax, a)
    ax.set_xlabel("top speed [rpm]")
    ax.set_ylabel("WOB [kN]")
    ax.set_title(f"severity contours: A solid, B dashed ({SEVERE:g} bold)", fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper left")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
