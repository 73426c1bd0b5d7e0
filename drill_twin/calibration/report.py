"""``calibrate --report DIR``: the paper's calibration figures for the user's logs, plus a summary.

* ``tob_vs_bit_speed.png``: TOB against bit speed, both logs, the interval means and the
  fitted law at each log's WOB (the paper's Figs. 5 and 8), every compared law drawn;
* ``bitrock_fit.csv``: the fitted curve on the log's intervals, columns
  ``bit_speed_rad_s,tob_log_nm,tob_model_nm`` (plus ``count``);
* ``bitrock_residuals.png``: model - log on the intervals, per compared law;
* ``process.png``: the process (h + H_exp(t))^2 from the steady log (Fig. 6);
* ``acf.png``: the empirical autocorrelation of H against the fitted exp(-kappa1 tau);
* ``psd_bit_speed.png``: PSD of the steady log's bit speed, measured and calibrated twin
  (Fig. 12), when a twin run is given;
* ``summary.txt``: :func:`summary_text`.

Axes and text use N m / N at lab scale and kN m / kN at field scale.

Each file is written to a temporary name and renamed, so a failure leaves no half file.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from .pipeline import CalibrationResult
from .text import fmt_force, fmt_torque
from .validation import ValidationRun
from ..errors import CalibrationError

__all__ = ["summary_text", "validation_table", "write_report", "psd", "write_fit_csv"]

_RPM = 30.0 / math.pi



def _ou_verdict(c) -> str:
    """The OU check's verdict in words: a check that could not be made says so, never 'NOT OU-like'."""
    if c.inconclusive:
        return "inconclusive (too short a log to refit at 2x and 4x decimation)"
    return "OU-like" if c.ou_like else "NOT Ornstein-Uhlenbeck-like"

def psd(w: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD of a bit-speed series [rpm^2/Hz] against frequency [Hz] (mean removed)."""
    from scipy.signal import welch

    x = np.asarray(w, float) * _RPM
    f, p = welch(x - x.mean(), fs=1.0 / dt_s, nperseg=min(x.size, 1024))
    return f, p


def validation_table(runs: Sequence[ValidationRun]) -> str:
    """Log next to twin, one block per log: severity, stick-slip period (spectral peak),
    bit-speed mean and std, time stuck, each with its tolerance and whether it is met,
    then a verdict line."""
    lines = []
    for r in runs:
        lines.append(f"{r.name}: {r.rpm:.1f} rpm, WOB {fmt_force(r.wob_kn * 1e3)}; twin: {r.realizations} "
                     f"realization(s) of {r.duration_s:.0f} s (mean +- std)")
        lines.append(f"  {'':40s}{'log':>10s}{'twin':>12s}{'':10s}{'tolerance':>22s}")
        for key, label, a, b, tol, ok in r.rows:
            sd = r.twin_stats_std.get(key, math.nan)
            mark = "n/a" if ok is None else ("ok" if ok else "DIFFERS")
            lines.append(f"  {label:40s}{a:10.3f}{b:12.3f} +- {sd:<6.3f}{tol:>22s}  {mark}")
        lines.append(f"  verdict: {'the twin reproduces this log' if r.verdict else 'the twin DIFFERS from this log: ' + ', '.join(r.failed)}")
    return "\n".join(lines)


def summary_text(res: CalibrationResult, runs: Sequence[ValidationRun] = ()) -> str:
    d, s = res.deterministic, res.stochastic
    ss = res.stick_slip
    lines = [
        "drill_twin calibration (paper Sec. 3, extended to the user's rig)",
        f"stick-slip log: {ss.name}: {ss.n} samples, {ss.duration_s:.1f} s at {ss.rate_hz:.4g} Hz, "
        f"WOB {fmt_force(ss.wob_n)}, severity {res.severity_stick_slip:.2f}, {ss.n_dropped} samples dropped"
        + (f", window {ss.window_s[0]:g}:{ss.window_s[1]:g} s" if ss.window_s else "")
        + (", sign flipped" if ss.sign < 0 else ""),
    ]
    if res.steady is not None:
        st = res.steady
        lines.append(f"steady log:     {st.name}: {st.n} samples, {st.duration_s:.1f} s at {st.rate_hz:.4g} Hz, "
                     f"WOB {fmt_force(st.wob_n)}, severity {res.severity_steady:.2f}, {st.n_dropped} samples dropped"
                     + (f", window {st.window_s[0]:g}:{st.window_s[1]:g} s" if st.window_s else "")
                     + (", sign flipped" if st.sign < 0 else ""))
    lines += [f"nominal speed:  {res.rpm:.2f} rpm; bit radius {d.r_bit_m:g} m", "",
              f"bit-rock law ({d.bins.w_rad_s.size} intervals, first dropped; selection: {d.selection}):"]
    for c in d.candidates:
        mark = "*" if c.law == d.law else " "
        coeffs = ", ".join(f"{k} = {v:.4g}" for k, v in c.coeffs.items())
        lines.append(f"  {mark} {c.law:9s} residual {100 * c.rms_rel:6.2f} % (rms {fmt_torque(c.residual_rms_nm)}), "
                     f"AIC {c.aic:.2f}, BIC {c.bic:.2f}: {coeffs}")
        lines += [f"      problem: {p}" for p in c.problems]
    lines.append(f"  residual of the chosen law: rms {fmt_torque(d.residual_rms_nm)}, max {fmt_torque(d.residual_max_nm)}; "
                 f"{d.nfev} evaluations")
    if s is not None:
        sp = s.params
        lines += [
            "stochastic (Eq. 23-32):",
            f"  nu1 = {sp.nu1:.4g} +- {s.nu1_std:.2g} s^2/rad^2   nu2 = {sp.nu2:.4g} +- {s.nu2_std:.2g} s/rad   "
            + (f"a0m = {sp.a0m:.4f} [-]" if d.law == "eq5" else f"level ratio (Eq. 31) {s.level:.4f}"),
            f"  (+- is the MLE's asymptotic 1 sigma) variance of H {sp.variance:.5f}, h {s.h:.5f}, "
            f"{s.ou.n_pairs} sample pairs at {s.ou.dt_s * 1e3:.3g} ms, {s.iterations} iterations, "
            f"estimated mean of H {s.ou.beta2:.2e}",
        ]
        if s.ou_check is not None:
            c = s.ou_check
            lines.append(f"  OU check: nu1 = {' / '.join(f'{v:.4g}' for v in c.nu1)}, nu2 = "
                         f"{' / '.join(f'{v:.4g}' for v in c.nu2)} at {' / '.join(f'{f}x' for f in c.factors)} "
                         f"decimation; autocorrelation vs exp(-kappa1 tau): max deviation {c.acf_max_dev:.3f}, "
                         f"minimum {c.acf_min:.3f}: {_ou_verdict(c)}")
    else:
        lines.append("stochastic: not calibrated (no steady log)")
    lines += [f"note: {n}" for n in res.notes]
    lines += [f"warning: {w}" for w in res.warnings]
    if runs:
        lines += ["", "validation (calibrated twin, continuous controller):", validation_table(runs)]
    return "\n".join(lines) + "\n"


def write_fit_csv(res: CalibrationResult, path: Path) -> Path:
    """``bit_speed_rad_s,tob_log_nm,tob_model_nm,count``: the chosen law on the log's intervals."""
    d = res.deterministic
    model = d.curve(d.bins.w_rad_s)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write("bit_speed_rad_s,tob_log_nm,tob_model_nm,count\n")
        for w, a, b, c in zip(d.bins.w_rad_s, d.bins.tob_nm, model, d.bins.counts):
            fh.write(f"{float(w)!r},{float(a)!r},{float(b)!r},{int(c)}\n")
    os.replace(tmp, path)
    return path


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
    """Write the figures, the fit CSV and the summary into ``out_dir`` (created); returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..core.bitrock import bit_torque

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CalibrationError(f"cannot create report directory {out}: {err.strerror}") from err
    written: list[Path] = []
    d, s = res.deterministic, res.stochastic
    logs = [(res.stick_slip, "0.55", "stick-slip log")] + ([(res.steady, "tab:green", "steady log")] if res.steady else [])
    tmax = max(float(np.max(np.abs(lg.tob_nm))) for lg, _c, _l in logs)
    tk, tunit = (1e3, "kN m") if tmax >= 1e4 else (1.0, "N m")

    # Figs. 5 / 8: TOB vs bit speed, every compared law
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for log, colour, label in logs:
        k = max(1, log.n // 4000)
        ax.plot(log.bit_speed_rad_s[::k] * _RPM, log.tob_nm[::k] / tk, ".", ms=1.5, color=colour, alpha=0.5,
                label=f"{label} (WOB {fmt_force(log.wob_n)})")
    ax.plot(d.bins.w_rad_s * _RPM, d.bins.tob_nm / tk, "ko", ms=3, label="interval means (fitted)")
    wmax = max(float(lg.bit_speed_rad_s.max()) for lg, _c, _l in logs)
    w = np.linspace(0.0, wmax, 400)
    styles = {"eq5": "r", "stribeck": "b", "linear": "m"}
    for c in d.candidates or ():
        tb = np.asarray(bit_torque(w, res.stick_slip.wob_n, d.r_bit_m, c.bitrock))
        ax.plot(w * _RPM, tb / tk, styles.get(c.law, "c") + ("-" if c.law == d.law else ":"), lw=1.5 if c.law == d.law else 1,
                label=f"{c.law} at {fmt_force(res.stick_slip.wob_n)} ({100 * c.rms_rel:.1f} %)")
    if res.steady is not None:
        tb = np.asarray(bit_torque(w, res.steady.wob_n, d.r_bit_m, res.twin_bitrock))
        ax.plot(w * _RPM, tb / tk, "g--", lw=1.2, label=f"twin's {d.law} at {fmt_force(res.steady.wob_n)}")
    ax.set_xlabel("bit speed [rpm]")
    ax.set_ylabel(f"TOB [{tunit}]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    p = out / "tob_vs_bit_speed.png"
    _save(fig, p)
    plt.close(fig)
    written.append(p)

    written.append(write_fit_csv(res, out / "bitrock_fit.csv"))

    # residuals on the intervals
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for c in d.candidates or ():
        ax.plot(d.bins.w_rad_s * _RPM, c.residuals_nm / tk, styles.get(c.law, "c") + ("o-" if c.law == d.law else ".:"),
                ms=3, lw=1, label=f"{c.law}: rms {100 * c.rms_rel:.1f} % of the mean TOB")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("bit speed [rpm]")
    ax.set_ylabel(f"model - log [{tunit}]")
    ax.set_title("bit-rock fit residuals on the intervals", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = out / "bitrock_residuals.png"
    _save(fig, p)
    plt.close(fig)
    written.append(p)

    if s is not None and res.steady is not None:
        # Fig. 6: (h + H_exp)^2
        fig, ax = plt.subplots(figsize=(7, 3.5))
        t = res.steady.t_s - res.steady.t_s[0]
        ax.plot(t, s.process, lw=0.6)
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("(h + H_exp)^2 [-]")
        ax.set_title(f"steady log; h = {s.h:.4f}, nu1 = {s.params.nu1:.4g}, nu2 = {s.params.nu2:.4g}", fontsize=9)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        p = out / "process.png"
        _save(fig, p)
        plt.close(fig)
        written.append(p)

        if s.ou_check is not None:
            c = s.ou_check
            fig, ax = plt.subplots(figsize=(7, 3.5))
            ax.plot(c.lags_s, c.acf_log, "k-", lw=1, label="empirical autocorrelation of H")
            ax.plot(c.lags_s, c.acf_model, "r--", lw=1.2, label=f"exp(-kappa1 tau), kappa1 = {s.ou.kappa1:.4g} 1/s")
            ax.axhline(0.0, color="0.5", lw=0.6)
            ax.set_xlabel("lag tau [s]")
            ax.set_ylabel("autocorrelation [-]")
            ax.set_title(_ou_verdict(c) + ("" if c.ou_like or c.inconclusive else ": nu1, nu2 depend on the rate"),
                         fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
            fig.tight_layout()
            p = out / "acf.png"
            _save(fig, p)
            plt.close(fig)
            written.append(p)

    # Fig. 12: PSD of the steady bit speed
    if steady_run is not None and res.steady is not None:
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
