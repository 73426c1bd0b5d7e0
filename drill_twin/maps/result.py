"""A severity map in memory: arrays over (rpm, WOB[, realization]) and their statistics.

A leaf module (numpy and the severity threshold only): the file formats
(:mod:`drill_twin.io.maparray`) and the figures (:mod:`drill_twin.maps.plot`) use it
without importing the rest of the maps package.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.severity import SEVERE

__all__ = ["MapResult"]


@dataclass(frozen=True)
class MapResult:
    """A (possibly partial) map: arrays indexed [i_rpm, i_wob(, r)]; NaN where missing."""

    spec_settings: dict[str, Any]
    rpm: NDArray[np.float64]
    wob_kn: NDArray[np.float64]
    det: NDArray[np.float64]
    sev: NDArray[np.float64] | None  # (n_rpm, n_wob, R) or None (deterministic map)
    percentile: float
    done: NDArray[np.bool_]
    blowups: tuple[tuple[float, float, int, float], ...] = field(default=())  # (rpm, wob, r, t)

    @property
    def stochastic(self) -> bool:
        return self.sev is not None

    def stats(self) -> dict[str, NDArray[np.float64]]:
        """Percentile, mean, std (ddof=1), ``p_severe`` (fraction with SSS > SEVERE) and counts
        over the valid realizations."""
        if self.sev is None:
            return {}
        shp = self.det.shape
        out = {k: np.full(shp, np.nan) for k in ("pct", "mean", "std", "p_severe")}
        out["n_valid"] = np.zeros(shp)
        out["n_blown_up"] = np.zeros(shp)
        for i in range(shp[0]):
            for j in range(shp[1]):
                if not self.done[i, j]:
                    continue
                s = self.sev[i, j]
                v = s[np.isfinite(s)]
                out["n_valid"][i, j] = v.size
                out["n_blown_up"][i, j] = s.size - v.size
                if v.size:
                    out["pct"][i, j] = np.percentile(v, self.percentile)
                    out["mean"][i, j] = v.mean()
                    out["std"][i, j] = v.std(ddof=1) if v.size > 1 else 0.0
                    out["p_severe"][i, j] = np.count_nonzero(v > SEVERE) / v.size
        return out

    def map_value(self) -> NDArray[np.float64]:
        """The map a plot shows: the stochastic percentile if stochastic, else deterministic."""
        return self.stats()["pct"] if self.stochastic else self.det
