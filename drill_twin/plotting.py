"""Time-series plots of a run: bit speed, top speed and torque on bit (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from .errors import ConfigError

__all__ = ["plot_runs"]


def plot_runs(runs: Sequence[tuple[str, "object"]], out: str | Path, title: str = "") -> Path:
    """Plot (label, SimResult-like) pairs: bit and top speed [rpm], TOB [kN m] over time.

    Each run needs ``t``, ``w_bit``, ``w_top``, ``tob`` arrays (SI).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    if out.parent and not out.parent.exists():
        raise ConfigError(f"cannot write {out}: directory {out.parent} does not exist")
    to_rpm = 30.0 / 3.141592653589793
    fig, axes = plt.subplots(len(runs), 2, figsize=(12, 2.6 * len(runs)), squeeze=False, sharex=True)
    for row, (label, r) in zip(axes, runs):
        row[0].plot(r.t, r.w_bit * to_rpm, lw=0.8, label="bit")
        row[0].plot(r.t, r.w_top * to_rpm, lw=0.8, label="top")
        row[0].set_ylabel("speed [rpm]")
        row[0].set_title(label, fontsize=9)
        row[0].legend(loc="upper right", fontsize=8)
        row[1].plot(r.t, r.tob / 1e3, lw=0.8, color="tab:red")
        row[1].set_ylabel("TOB [kN m]")
        for ax in row:
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
