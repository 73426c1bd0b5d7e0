"""Stick-slip severity (Eq. 33)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["severity", "severity_from_extrema", "SEVERE"]

SEVERE = 0.8  # SSS above this is severe stick-slip


def severity_from_extrema(w_max: float | np.ndarray, w_min: float | np.ndarray, omega_set: float) -> float | np.ndarray:
    """SSS = (max w_b - min w_b) / (2 Omega) from running extrema [rad/s]."""
    return (w_max - w_min) / (2.0 * omega_set)


def severity(t: ArrayLike, w_bit: ArrayLike, omega_set: float, window_s: float | None = 60.0) -> float:
    """SSS of the bit-speed samples in the last ``window_s`` seconds (all if None)."""
    t = np.asarray(t, dtype=float)
    w = np.asarray(w_bit, dtype=float)
    if window_s is not None:
        w = w[t >= t[-1] - window_s - 1e-9]
    return float(severity_from_extrema(w.max(), w.min(), omega_set))
