"""``calibrate --report DIR``: the paper's calibration figures for the user's logs, plus a summary.

* ``tob_vs_bit_speed.png``: TOB against bit speed, both logs, the interval means and the
  fitted Eq. 5 curve at each log's WOB (the paper's Figs. 5 and 8);
* ``process.png``: the process (h + H_exp(t))^2 from the steady log (Fig. 6);
* ``psd_bit_speed.png``: PSD of the steady log's bit speed, measured and calibrated twin
  (Fig. 12), when a twin run is given;
* ``summary.txt``: :func:`summary_text`.

Each file is written to a temporary name and renamed, so a failure leaves no half file.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from .core.calibration import CalibrationResult, ValidationRun
from .errors import CalibrationError

__all__ = ["summary_text", "validation_table", "write_report", "psd"]

_RPM = 30.0 / math.pi


def psd(w: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD of a bit-speed series [rpm^2/Hz] against frequency [Hz] (mean removed)."""
    from scipy.signal import welch

    x = np.asarray(w, float) * _RPM
    f, p = welch(x - x.mean(), fs=1.0 / dt_s, nperseg=min(x.size, 1024))
    return f, p


def validation_table(runs: Sequence[ValidationRun]) -> str:
    """Severity and bit-speed statistics, log next to twin, one block per log."""
    lines = []
    keys = (("severity", "severity [-]"), ("mean_rpm", "bit speed mean [rpm]"), ("std_rpm", "bit speed std [rpm]"),
            ("min_rpm", "bit speed min [rpm]"), ("max_rpm", "bit speed max [rpm]"),
            ("stick_fraction", "time stuck (< 0.1 Omega) [-]"))
    for r in runs:
        lines.append(f"{r.name}: {r.rpm:.1f} rpm, {r.wob_kn:.1f} kN; twin: {r.realizations} realization(s) of "
                     f"{r.duration_s:.0f} s, mean +- std")
        lines.append(f"  {'':32s}{'log':>10s}{'twin':>12s}")
        for k, label in keys:
            lines.append(f"  {label:32s}{r.log_stats[k]:10.3f}{r.twin_stats[k]:12.3f} +- {r.twin_stats_std[k]:.3f}")
    return "\n".join(lines)


def summary_text(res: CalibrationResult, runs: Sequence[ValidationRun] = ()) -> str:
    d, s = res.deterministic, res.stochastic
    b, sp = d.bitrock, s.params
    lines = [
        "drill_twin calibration (paper Sec. 3)",
        f"stick-slip log: {res.stick_slip.name}: {res.stick_slip.n} samples, {res.stick_slip.duration_s:.1f} s, "
        f"WOB {res.stick_slip.wob_n / 1e3:.1f} kN, severity {res.severity_stick_slip:.2f}, "
        f"{res.stick_slip.n_dropped} samples dropped",
        f"steady log:     {res.steady.name}: {res.steady.n} samples, {res.steady.duration_s:.1f} s, "
        f"WOB {res.steady.wob_n / 1e3:.1f} kN, severity {res.severity_steady:.2f}, {res.steady.n_dropped} samples dropped",
        f"nominal speed:  {res.rpm:.2f} rpm",
        "",
        f"deterministic (Eq. 19, {d.bins.w_rad_s.size} intervals, first dropped):",
        f"  a0 = {b.a0:.4f} [-]   a1 = {b.a1:.4f} s/rad   a2 = {b.a2:.4f} s/rad   a3 = {b.a3:.4f} s^2/rad^2",
        f"  residual rms {d.residual_rms_nm:.1f} N m, max {d.residual_max_nm:.1f} N m; "
        f"{d.nfev} evaluations over {d.starts} starts",
        "stochastic (Eq. 23-32):",
        f"  nu1 = {sp.nu1:.4f} +- {s.nu1_std:.4f} s^2/rad^2   nu2 = {sp.nu2:.5f} +- {s.nu2_std:.5f} s/rad   "
        f"a0m = {sp.a0m:.4f} [-]",
        f"  (+- is the MLE's asymptotic 1 sigma) variance of H {sp.variance:.5f}, h {s.h:.5f}, "
        f"{s.ou.n_pairs} sample pairs at {s.ou.dt_s * 1e3:.1f} ms, {s.iterations} iterations, "
        f"estimated mean of H {s.ou.beta2:.2e}",
    ]
    lines += [f"note: {n}" for n in res.notes]
    if runs:
        lines += ["", "validation (calibrated stochastic twin, continuous controller):", validation_table(runs)]
    return "\n".join(lines) + "\n"


def _save(fig: object, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}.png")
    try:
        fig.savefig(tmp, dpi=110)  # type: ignore[attr-defined]
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_report(res: CalibrationResult, out_dir: str | os.PathLike[str], steady_run: ValidationRun | None = None,
                 runs: Sequence[ValidationRun] = ()) -> list[Path]:
    """Write the figures and summary into ``out_dir`` (created); returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CalibrationError(f"cannot create report directory {out}: {err.strerror}") from err
    written: list[Path] = []
    d, s = res.deterministic, res.stochastic

    # Figs. 5 / 8: TOB vs bit speed
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for log, colour, label in ((res.stick_slip, "0.55", "stick-slip log"), (res.steady, "tab:green", "steady log")):
        k = max(1, log.n // 4000)
        ax.plot(log.bit_speed_rad_s[::k] * _RPM, log.tob_nm[::k] / 1e3, ".", ms=1.5, color=colour, alpha=0.5,
                label=f"{label} ({log.wob_n / 1e3:.0f} kN)")
    ax.plot(d.bins.w_rad_s * _RPM, d.bins.tob_nm / 1e3, "ko", ms=3, label="interval means (fitted)")
    w = np.linspace(0.0, max(res.stick_slip.bit_speed_rad_s.max(), res.steady.bit_speed_rad_s.max()), 400)
    for log, style in ((res.stick_slip, "r-"), (res.steady, "b--")):
        tb = log.wob_n * d.r_bit_m * d.bitrock.a0 * _shape(w, d)
        ax.plot(w * _RPM, tb / 1e3, style, lw=1.5, label=f"Eq. 5 fit at {log.wob_n / 1e3:.0f} kN")
    ax.set_xlabel("bit speed [rpm]")
    ax.set_ylabel("TOB [kN m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = out / "tob_vs_bit_speed.png"
    _save(fig, p)
    plt.close(fig)
    written.append(p)

    # Fig. 6: (h + H_exp)^2
    fig, ax = plt.subplots(figsize=(7, 3.5))
    t = res.steady.t_s - res.steady.t_s[0]
    ax.plot(t, s.process, lw=0.6)
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("(h + H_exp)^2 [-]")
    ax.set_title(f"steady log; h = {s.h:.4f}, nu1 = {s.params.nu1:.4f}, nu2 = {s.params.nu2:.4f}", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    p = out / "process.png"
    _save(fig, p)
    plt.close(fig)
    written.append(p)

    # Fig. 12: PSD of the steady bit speed
    if steady_run is not None:
        fig, ax = plt.subplots(figsize=(7, 4))
        f, pm = psd(res.steady.bit_speed_rad_s, res.steady.dt_s)
        ax.semilogy(f[1:], pm[1:], label="log", lw=1)
        dt_twin = float(np.median(np.diff(steady_run.t_s)))
        spectra = [psd(w, dt_twin) for w in steady_run.w_bit_rad_s]
        f2, p2 = spectra[0][0], np.mean([sp[1] for sp in spectra], axis=0)
        ax.semilogy(f2[1:], p2[1:], lw=1,
                    label=f"calibrated twin (mean of {steady_run.realizations} realization(s), no sensor noise)")
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("PSD of bit speed [rpm^2/Hz]")
        ax.set_xlim(0, min(f[-1], f2[-1]))
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        p = out / "psd_bit_speed.png"
        _save(fig, p)
        plt.close(fig)
        written.append(p)

    p = out / "summary.txt"
    tmp = p.with_name(f".{p.name}.tmp{os.getpid()}")
    tmp.write_text(summary_text(res, runs))
    os.replace(tmp, p)
    written.append(p)
    return written


def _shape(w: np.ndarray, d: object) -> np.ndarray:
    from .core.bitrock import friction_shape

    return np.asarray(friction_shape(w, d.bitrock))  # type: ignore[attr-defined]
