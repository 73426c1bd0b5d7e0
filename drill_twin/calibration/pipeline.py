"""Both calibration steps on conditioned logs, the plausibility checks, and the result."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import CalibrationError
from ..core.bitrock import LAW_COEFFS
from .conditioning import STICK_FRACTION, LogData, log_severity, sticks
from .bitrock_fit import MAX_RMS, DeterministicFit, bin_tob, fit_bitrock, scale_level
from .ou_fit import StochasticFit, fit_stochastic
from .text import fmt_force

__all__ = ["CalibrationResult", "calibrate", "RPM_RANGE", "MU_RANGE", "STEADY_SEVERITY_MAX"]

#: Nominal speeds outside this range [rpm] are likely a unit slip (rad/s vs rpm).
RPM_RANGE = (1.0, 400.0)
#: Friction levels (a0 of Eq. 5, mu_s, the mean TOB / (WOB R)) that rock and rig brakes give.
MU_RANGE = (0.01, 2.0)
#: Intervals whose mean speed is under this fraction of the stick-slip log's mean speed (~Omega)
#: are the stuck bit, not the law.
STUCK_SPEED_FRACTION = 0.02
#: A "steady" window whose severity is above this is not steady rotation.
STEADY_SEVERITY_MAX = 0.3


@dataclass(frozen=True)
class CalibrationResult:
    """Both steps (``stochastic`` is None without a steady log), plus what the logs showed.

    ``warnings``: plausibility findings (printed as ``warning:`` lines); ``notes``: what
    was done on the user's behalf.
    """

    deterministic: DeterministicFit
    stochastic: StochasticFit | None
    omega_rad_s: float
    stick_slip: LogData
    steady: LogData | None
    severity_stick_slip: float
    severity_steady: float
    notes: tuple[str, ...] = field(default_factory=tuple)
    warnings: tuple[str, ...] = field(default_factory=tuple)
    accepted: bool = False

    @property
    def rpm(self) -> float:
        return self.omega_rad_s * 30.0 / math.pi

    @property
    def law(self) -> str:
        return self.deterministic.law

    @property
    def twin_bitrock(self):  # -> BitRockParams
        """The law the twin runs: the stick-slip fit, for the laws other than Eq. 5 scaled
        by the steady log's level (Eq. 31's mean ratio) when the process was calibrated."""
        b = self.deterministic.bitrock
        if self.stochastic is not None and b.law != "eq5":
            return scale_level(b, self.stochastic.level)
        return b

    def to_params(self) -> dict[str, object]:
        """Flat ROS parameters: the real ones (``bitrock_law``, the law's coefficients,
        ``stochastic``, nu1, nu2, a0m for Eq. 5) and metadata under ``calibration.*``
        (never the twin's own operating point)."""
        d, st = self.deterministic, self.stochastic
        b = self.twin_bitrock
        out: dict[str, object] = {"bitrock_law": b.law}
        for k in LAW_COEFFS[b.law]:
            out[k] = float(getattr(b, k))
        if b.law != "eq5":
            out["sign_eps_rad_s"] = float(b.sign_eps_rad_s)
        out["stochastic"] = st is not None
        if st is not None:
            s = st.params
            out.update({"nu1": s.nu1, "nu2": s.nu2})
            if b.law == "eq5":
                out["a0m"] = s.a0m
        meta: dict[str, object] = {
            "law": d.law,
            "law_selection": d.selection,
            "rpm": self.rpm,
            "bit_radius_m": d.r_bit_m,
            "wob_kn_stick_slip": self.stick_slip.wob_n / 1e3,
            "severity_stick_slip": self.severity_stick_slip,
            "samples_stick_slip": self.stick_slip.n,
            "dropped_stick_slip": self.stick_slip.n_dropped,
            "sign_stick_slip": self.stick_slip.sign,
            "bins_used": int(d.bins.w_rad_s.size),
            "residual_rms_nm": d.residual_rms_nm,
            "residual_max_nm": d.residual_max_nm,
            "residual_rms_rel": d.rms_rel,
            "fit_nfev": d.nfev,
            "accepted_with_problems": bool(self.accepted and d.problems),
        }
        if self.stick_slip.window_s is not None:
            meta["stick_slip_window_s"] = f"{self.stick_slip.window_s[0]:g}:{self.stick_slip.window_s[1]:g}"
        for c in d.candidates:
            meta[f"compare.{c.law}.aic"] = c.aic
            meta[f"compare.{c.law}.bic"] = c.bic
            meta[f"compare.{c.law}.residual_rms_rel"] = c.rms_rel
        if b.law != "eq5" and st is not None:
            for k in LAW_COEFFS[b.law]:
                meta[f"stick_slip_fit.{k}"] = float(getattr(d.bitrock, k))
        if st is not None and self.steady is not None:
            s = st.params
            meta.update({
                "wob_kn_steady": self.steady.wob_n / 1e3,
                "severity_steady": self.severity_steady,
                "samples_steady": self.steady.n,
                "dropped_steady": self.steady.n_dropped,
                "sign_steady": self.steady.sign,
                "iterations": st.iterations,
                "h": st.h,
                "variance": s.variance,
                "nu1_std": st.nu1_std,
                "nu2_std": st.nu2_std,
                "h_mean_beta2": st.ou.beta2,
                "dt_s": st.ou.dt_s,
                "decimation": st.decimation,
                "level_ratio": st.level,
            })
            if self.steady.window_s is not None:
                meta["steady_window_s"] = f"{self.steady.window_s[0]:g}:{self.steady.window_s[1]:g}"
            if st.ou_check is not None:
                meta["ou_like"] = st.ou_check.ou_like
                meta["ou_check.inconclusive"] = st.ou_check.inconclusive
                meta["ou_check.factors"] = ",".join(map(str, st.ou_check.factors))
                meta["ou_check.nu1"] = ",".join(f"{v:.6g}" for v in st.ou_check.nu1)
                meta["ou_check.nu2"] = ",".join(f"{v:.6g}" for v in st.ou_check.nu2)
        out.update({f"calibration.{k}": v for k, v in meta.items()})
        return out


def _plausibility(det: DeterministicFit, ss: LogData, st: LogData | None, rpm: float,
                  sss_st: float) -> list[str]:
    out: list[str] = []
    if not RPM_RANGE[0] <= rpm <= RPM_RANGE[1]:
        out.append(f"nominal speed {rpm:.4g} rpm is outside {RPM_RANGE[0]:g}-{RPM_RANGE[1]:g} rpm that drilling and "
                   "rigs use: a unit slip? (a log in rpm read as rad/s gives 9.5x too much: give --bit-speed-unit "
                   "rpm; in rad/s read as rpm, 9.5x too little) or give --rpm")
    lo, hi = MU_RANGE
    b = det.bitrock
    level_name = "a0" if b.law == "eq5" else "mu_s"
    level = b.a0 if b.law == "eq5" else b.mu_s
    turning = ss.bit_speed_rad_s > 0.2 * float(np.quantile(ss.bit_speed_rad_s, 0.9))
    mu_eff = float(np.mean(ss.tob_nm[turning])) / (ss.wob_n * det.r_bit_m)
    hint = ("check --tob-unit (N.m / kN.m), --wob-unit (N / kN) and --bit-radius-m "
            f"(R = {det.r_bit_m:g} m, WOB {fmt_force(ss.wob_n)})")
    if not lo <= level <= hi:
        out.append(f"{b.law}: {level_name} = {level:.4g} is outside {lo:g}-{hi:g}, what rock (or a rig's brake) "
                   f"gives: {hint}")
    if not lo <= mu_eff <= hi:
        out.append(f"{ss.name}: the mean TOB while turning is {mu_eff:.4g} x WOB x R, outside {lo:g}-{hi:g}: {hint}")
    if st is not None and sss_st > STEADY_SEVERITY_MAX:
        out.append(f"{st.name}: the 'steady' window's severity is {sss_st:.2f} (> {STEADY_SEVERITY_MAX:g}): it is not "
                   "steady rotation, so the OU simplification (w_b ~ Omega, Eq. 20) is rough; choose a calmer "
                   "--steady-window")
    return out


def calibrate(stick_slip: LogData, steady: LogData | None, r_bit_m: float, *, omega_rad_s: float | None = None,
              n_bins: int = 100, drop_first: int = 1, max_nfev: int = 2000, rel_tol: float = 1e-3,
              max_iterations: int = 50, law: str = "eq5", max_rms: float = MAX_RMS, accept: bool = False,
              decimate_hz: float | None = None, seed: int = 0, criterion: str = "bic",
              base=None) -> CalibrationResult:  # base: BitRockParams | None
    """Both calibration steps (the stochastic one only with a ``steady`` log).

    ``omega_rad_s`` is the nominal (top-drive) speed; default the steady log's mean bit
    speed (or the stick-slip log's, whose mean over whole cycles is the top speed).
    Refuses a stick-slip log whose bit never sticks and a steady log whose bit does. A
    law fit with a coefficient on its search box or a relative RMS residual above
    ``max_rms`` raises, naming the coefficient, the bound and the likely cause, unless
    ``accept`` (then its problems are in ``warnings``). ``decimate_hz`` fits the process
    on the steady log subsampled to about that rate.
    """
    if not (math.isfinite(r_bit_m) and r_bit_m > 0):
        raise CalibrationError(f"bit radius must be positive [m], got {r_bit_m!r}")
    notes: list[str] = [*stick_slip.notes, *(steady.notes if steady else ())]
    warnings: list[str] = [*stick_slip.warnings, *(steady.warnings if steady else ())]
    if omega_rad_s is None:
        src = steady if steady is not None else stick_slip
        omega_rad_s = float(np.mean(src.bit_speed_rad_s))
        notes.append(f"nominal speed taken as the {'steady' if steady is not None else 'stick-slip'} log's mean bit "
                     f"speed, {omega_rad_s * 30 / math.pi:.2f} rpm (give --rpm to set it)")
    if not (math.isfinite(omega_rad_s) and omega_rad_s > 0):
        raise CalibrationError(f"nominal speed must be positive, got {omega_rad_s!r} rad/s")
    sss_ss = log_severity(stick_slip.bit_speed_rad_s, omega_rad_s)
    sss_st = log_severity(steady.bit_speed_rad_s, omega_rad_s) if steady is not None else math.nan
    rpm = omega_rad_s * 30 / math.pi
    if not sticks(stick_slip.bit_speed_rad_s, omega_rad_s):
        lo = float(np.quantile(stick_slip.bit_speed_rad_s, 0.01))
        raise CalibrationError(
            f"{stick_slip.name}: no stick-slip in the stick-slip log (severity {sss_ss:.2f}; the bit never comes "
            f"below {lo * 30 / math.pi:.1f} rpm, need <= {STICK_FRACTION * rpm:.1f} rpm at {rpm:.1f} rpm nominal); "
            "the deterministic fit needs the full speed range of a stick-slip log")
    if steady is not None and sticks(steady.bit_speed_rad_s, omega_rad_s):
        raise CalibrationError(
            f"{steady.name}: the steady log shows stick-slip (severity {sss_st:.2f}, the bit comes to rest); the "
            "stochastic step needs a log (or --steady-window) without stick-slip, where the bit turns at ~Omega")
    # the first interval (the paper's rule) and any whose mean speed is under 2 % of the stick-slip log's mean
    # speed (the stuck bit's noise); the log's own mean, so that --rpm does not move the law fit
    bins = bin_tob(stick_slip.bit_speed_rad_s, stick_slip.tob_nm, n_bins, drop_first,
                   min_speed_rad_s=STUCK_SPEED_FRACTION * float(np.mean(stick_slip.bit_speed_rad_s)))
    det = fit_bitrock(bins, stick_slip.wob_n, r_bit_m, law=law, max_nfev=max_nfev, max_rms=max_rms, seed=seed,
                      criterion=criterion, base=base)
    warnings += _plausibility(det, stick_slip, steady, rpm, sss_st)
    if det.chosen is not None:
        notes += list(det.chosen.findings)
    if det.problems:
        if not accept:
            also = "".join(f"; also: {w}" for w in warnings if "outside" in w)
            raise CalibrationError("; ".join(det.problems) + also + "; nothing written (--accept writes it anyway)")
        warnings += [f"{p} (written anyway: --accept)" for p in det.problems]
    sto = None
    if steady is not None:
        k = 1
        if decimate_hz is not None:
            if not (math.isfinite(decimate_hz) and decimate_hz > 0):
                raise CalibrationError(f"--decimate-hz must be a positive rate [Hz], got {decimate_hz!r}")
            k = max(1, int(round(steady.rate_hz / decimate_hz)))
            notes.append(f"stochastic fit on every {k}-th sample of the steady log: {steady.rate_hz / k:.4g} Hz "
                         f"(asked {decimate_hz:g} Hz)")
        sto = fit_stochastic(steady, det.bitrock, r_bit_m, omega_rad_s, rel_tol=rel_tol,
                             max_iterations=max_iterations, decimate=k)
        if sto.ou_check is not None and sto.ou_check.warning:  # not OU-like, or inconclusive
            warnings.append(f"{steady.name}: {sto.ou_check.warning}")
        if det.law != "eq5" and abs(sto.level - 1.0) > 0.1:
            notes.append(f"{det.law}: the steady log's torque is {sto.level:.3f} x the stick-slip fit's (Eq. 31); "
                         "the twin's law is scaled to it (the stick-slip fit is kept as calibration.stick_slip_fit.*)")
    else:
        notes.append("no steady log: the stochastic step is skipped (stochastic: false); give --steady or "
                     "--steady-window to calibrate nu1, nu2")
    return CalibrationResult(deterministic=det, stochastic=sto, omega_rad_s=float(omega_rad_s), stick_slip=stick_slip,
                             steady=steady, severity_stick_slip=sss_ss, severity_steady=sss_st, notes=tuple(notes),
                             warnings=tuple(warnings), accepted=accept)
