"""Calibration of the twin from downhole logs, after the paper's Section 3 (pure numpy/scipy).

Two steps (model-notes section 7):

1. **Deterministic** (Eq. 19), on the stick-slip log: the bit-speed range is split into
   100 equal intervals, TOB is averaged per interval and attributed to the interval's
   mean bit speed, the first interval (speeds near zero, sensor noise, negative speeds) is
   dropped, and a bounded least-squares fit gives a0..a3 of Eq. 5 within the Eq. 19 bounds.
2. **Stochastic** (Eq. 20-32), on the steady (no stick-slip) log, where w_b ~ Omega and H
   is an Ornstein-Uhlenbeck process with kappa1 = nu1 Omega^2, kappa2 = nu2 Omega:
   the ratio r(t) = T_exp / T_model, a0m = a0 mean(r) (Eq. 31), H_exp = sqrt(r a0/a0m) - h
   (Eq. 32) and the closed-form OU maximum-likelihood estimate (Eq. 23-27), iterated on h
   until nu1 and nu2 change by less than 0.1 %.

Note on the iteration: Eq. 24-26 estimate the mean of H (beta2) along with beta1 and
beta3, and a change of h only shifts H_exp by a constant, so nu1 and nu2 do not depend on
h: the scheme converges on its second pass. It is kept as the paper states it; the
estimated mean beta2 (ideally 0) is reported as a consistency check.

All inputs are SI: time [s], bit speed [rad/s], torque [N m], WOB [N]. Every failure a
user's data can cause raises :class:`~drill_twin.errors.CalibrationError` with a message
that says what was found.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from ..config import BitRockParams, StochasticParams
from ..errors import CalibrationError
from .bitrock import friction_shape

__all__ = [
    "EQ19_BOUNDS",
    "MIN_SAMPLES",
    "NanPolicy",
    "LogData",
    "BinnedCurve",
    "DeterministicFit",
    "OUEstimate",
    "StochasticFit",
    "CalibrationResult",
    "prepare_log",
    "align_to",
    "log_severity",
    "bin_tob",
    "fit_bitrock",
    "torque_ratio",
    "ou_mle",
    "fit_stochastic",
    "calibrate",
    "bit_speed_stats",
    "ValidationRun",
    "validation_runs",
]

#: Eq. 19: 0 <= a0 <= 10, 0 <= a1 <= 5, 0 <= a2 <= 15, 0 <= a3 <= 10.
EQ19_BOUNDS: tuple[tuple[float, float, float, float], tuple[float, float, float, float]] = (
    (0.0, 0.0, 0.0, 0.0),
    (10.0, 5.0, 15.0, 10.0),
)
#: Fewest valid samples a log must have (10 s at the DMM's 50 Hz).
MIN_SAMPLES = 500
#: The bit "sticks" when it comes within this fraction of Omega of rest.
STICK_FRACTION = 0.1

NanPolicy = Literal["refuse", "skip"]
FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- log data
@dataclass(frozen=True)
class LogData:
    """One log, aligned and cleaned: equal-length SI arrays on the TOB time stamps.

    ``t_s`` [s] strictly increasing, ``bit_speed_rad_s`` [rad/s], ``tob_nm`` [N m];
    ``wob_n`` [N] is the log's mean weight on bit; ``n_dropped`` counts the TOB stamps
    left out (NaN/inf under ``nan="skip"``, or outside the bit-speed/WOB span), not
    counting those skipped at the start on purpose.
    """

    name: str
    t_s: FloatArray
    bit_speed_rad_s: FloatArray
    tob_nm: FloatArray
    wob_n: float
    n_dropped: int = 0
    notes: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return int(self.t_s.size)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def dt_s(self) -> float:
        """Median sample spacing [s]."""
        return float(np.median(np.diff(self.t_s)))


def _check_time(name: str, what: str, t: FloatArray) -> None:
    """Refuse non-finite stamps and time going backwards (repeats are judged by :func:`_irregular`)."""
    if t.size and not np.all(np.isfinite(t)):
        raise CalibrationError(f"{name}: {what} has non-finite time stamps")
    d = np.diff(t)
    bad = np.flatnonzero(d < 0)
    if bad.size:
        i = int(bad[0])
        raise CalibrationError(
            f"{name}: time goes backwards in {what} at sample {i + 1} "
            f"({t[i + 1] - t[0]:.6g} s after the start, previous sample at {t[i] - t[0]:.6g} s; "
            f"{bad.size} such place(s)); the log's time stamps must increase"
        )


def _irregular(t: FloatArray) -> str | None:
    """Why the stamps are not a sampling clock (repeats, or > 1 % of intervals under 3/4 of
    the median: receive-time jitter), or None. Longer gaps (dropouts) are fine."""
    d = np.diff(t)
    med = float(np.median(d)) if d.size else 0.0
    if not med > 0:
        return f"{int(np.count_nonzero(d == 0))} repeated stamps"
    short = int(np.count_nonzero(d < 0.75 * med))
    if short > 0.01 * d.size:
        return (f"{int(np.count_nonzero(d == 0))} repeated stamps, {short} intervals under 3/4 of the median "
                f"{med * 1e3:.3g} ms, gaps up to {float(d.max()):.3g} s")
    return None


def align_to(t_ref: FloatArray, t: FloatArray, values: FloatArray) -> FloatArray:
    """``values`` sampled at ``t`` brought onto ``t_ref`` (exact when the stamps are equal,
    else linear interpolation; NaN outside ``t``'s span)."""
    t_ref = np.asarray(t_ref, dtype=float)
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float)
    if t.shape == t_ref.shape and np.array_equal(t, t_ref):
        return values.copy()
    if t.size == 0:
        return np.full(t_ref.shape, np.nan)
    out = np.interp(t_ref, t, values)
    out[(t_ref < t[0]) | (t_ref > t[-1])] = np.nan
    return out


def prepare_log(name: str, t_bit_s: FloatArray, bit_speed_rad_s: FloatArray, t_tob_s: FloatArray,
                tob_nm: FloatArray, *, wob_n: float | None = None, t_wob_s: FloatArray | None = None,
                wob_series_n: FloatArray | None = None, nan: NanPolicy = "refuse",
                min_samples: int = MIN_SAMPLES, rate_hz: float | None = None, skip_s: float = 0.0) -> LogData:
    """Check, align and clean one log (SI inputs, time in seconds).

    Time must never go backwards. Sample times: with ``rate_hz``, sample i of bit speed
    and TOB (paired by index; equal counts needed) is at i / rate_hz (a fixed-rate sensor
    whose messages carry no stamp of their own); without it, the stamps themselves when
    they are a clean sampling clock, else (receive-time jitter, repeats; a recorder's log
    time under sim time looks like that) index pairing at the mean rate, with a note.
    Bit speed (and a logged WOB) are brought onto the TOB time stamps. The first
    ``skip_s`` seconds (after the first TOB sample) are left out (start-up transients). NaN/inf samples are counted per series; ``nan="refuse"`` raises,
    ``nan="skip"`` drops them. The WOB is either the constant ``wob_n`` or the mean of
    the logged WOB series.
    """
    if nan not in ("refuse", "skip"):
        raise CalibrationError(f"nan policy must be 'refuse' or 'skip', got {nan!r}")
    series = {"bit speed": (np.asarray(t_bit_s, float), np.asarray(bit_speed_rad_s, float)),
              "TOB": (np.asarray(t_tob_s, float), np.asarray(tob_nm, float))}
    if wob_n is None:
        if t_wob_s is None or wob_series_n is None:
            raise CalibrationError(f"{name}: no WOB: log a WOB topic or give the WOB value")
        series["WOB"] = (np.asarray(t_wob_s, float), np.asarray(wob_series_n, float))
    elif not (math.isfinite(wob_n) and wob_n > 0):
        raise CalibrationError(f"{name}: WOB must be a positive finite number [N], got {wob_n!r}")
    for what, (t, v) in series.items():
        if t.shape != v.shape or t.ndim != 1:
            raise CalibrationError(f"{name}: {what} time and value arrays differ in shape ({t.shape} vs {v.shape})")
        if t.size < (min_samples if what != "WOB" else 1):
            raise CalibrationError(f"{name}: too few {what} samples: {t.size} (need at least {min_samples})")
        _check_time(name, what, t)
    bad_counts = {what: int(np.count_nonzero(~np.isfinite(v))) for what, (t, v) in series.items()}
    n_bad = sum(bad_counts.values())
    if n_bad and nan == "refuse":
        detail = ", ".join(f"{k}: {c} of {series[k][1].size}" for k, c in bad_counts.items() if c)
        raise CalibrationError(f"{name}: {n_bad} NaN/inf samples ({detail}); pass --nan skip to drop them")
    notes: list[str] = []
    nb, nt = series["bit speed"][0].size, series["TOB"][0].size
    why = None if rate_hz is not None else (_irregular(series["TOB"][0]) or _irregular(series["bit speed"][0]))
    if rate_hz is not None or why is not None:
        if nb != nt:
            if abs(nb - nt) > max(2, min(nb, nt) // 1000):
                raise CalibrationError(
                    f"{name}: cannot pair bit speed and TOB: {nb} and {nt} samples, and "
                    + (f"the time stamps are not a sampling clock ({why})" if why else "--sample-rate-hz pairs by index"))
            m = min(nb, nt)  # a message or two lost (typically the last, at shutdown): pair the first m
            notes.append(f"{name}: bit speed and TOB counts differ ({nb} vs {nt}); paired by index over the first {m}")
            series["bit speed"] = (series["bit speed"][0][:m], series["bit speed"][1][:m])
            series["TOB"] = (series["TOB"][0][:m], series["TOB"][1][:m])
            nt = m
        tt = series["TOB"][0]
        if rate_hz is None:
            rate = (nt - 1) / float(tt[-1] - tt[0]) if tt[-1] > tt[0] else 0.0
            if not rate > 0:
                raise CalibrationError(f"{name}: all time stamps are equal: give the sample rate (--sample-rate-hz)")
            notes.append(f"{name}: time stamps are not a sampling clock ({why}); samples taken as evenly spaced at "
                         f"the mean rate {rate:.4g} Hz (give --sample-rate-hz to set it)")
        else:
            if not (math.isfinite(rate_hz) and rate_hz > 0):
                raise CalibrationError(f"sample rate must be positive [Hz], got {rate_hz!r}")
            rate = float(rate_hz)
        t_idx = tt[0] + np.arange(nt) / rate
        series["bit speed"] = (t_idx, series["bit speed"][1])
        series["TOB"] = (t_idx, series["TOB"][1])
        if "WOB" in series:  # only its mean is used: any finite sample counts
            series["WOB"] = (t_idx[[0, -1]], np.full(2, np.mean(series["WOB"][1][np.isfinite(series["WOB"][1])])
                                                     if np.isfinite(series["WOB"][1]).any() else np.nan))
    # align with the bad samples still in: a TOB stamp next to a bad bit-speed sample
    # interpolates to NaN and is dropped with it, never bridged over
    t_ref, tob = series["TOB"]
    with np.errstate(invalid="ignore"):
        w = align_to(t_ref, *series["bit speed"])
        keep = np.isfinite(tob) & np.isfinite(w)
        if "WOB" in series:
            wob_al = align_to(t_ref, *series["WOB"])
            keep &= np.isfinite(wob_al)
    n_skipped = int(np.count_nonzero(keep & (t_ref - t_ref[0] < skip_s)))
    keep &= t_ref - t_ref[0] >= skip_s
    n_keep = int(np.count_nonzero(keep))
    if n_keep < min_samples:
        raise CalibrationError(
            f"{name}: too few usable samples: {n_keep} where bit speed, TOB{' and WOB' if 'WOB' in series else ''} "
            f"overlap and are finite (need at least {min_samples})")
    if "WOB" in series:
        wob_n = float(np.mean(wob_al[keep]))
        if not wob_n > 0:
            raise CalibrationError(f"{name}: the logged WOB averages {wob_n:.6g} N; it must be positive")
    n_dropped = int(tob.size - n_keep - n_skipped)
    return LogData(name=name, t_s=t_ref[keep], bit_speed_rad_s=w[keep], tob_nm=tob[keep], wob_n=float(wob_n),
                   n_dropped=n_dropped, notes=tuple(notes))


def log_severity(w: FloatArray, omega: float) -> float:
    """SSS of a log (Eq. 33) from the 0.1 / 99.9 % bit-speed quantiles (robust to spikes)."""
    lo, hi = np.quantile(w, [0.001, 0.999])
    return float((hi - lo) / (2.0 * omega))


def _sticks(w: FloatArray, omega: float) -> bool:
    return bool(np.quantile(w, 0.01) <= STICK_FRACTION * omega)


# --------------------------------------------------------------------------- deterministic
@dataclass(frozen=True)
class BinnedCurve:
    """Interval means of the TOB-vs-bit-speed cloud (empty intervals left out).

    ``w_rad_s`` [rad/s] the mean bit speed per interval, ``tob_nm`` [N m] the mean TOB,
    ``counts`` samples per interval, ``edges_rad_s`` the 101 interval edges,
    ``dropped_first`` how many leading intervals were ignored.
    """

    w_rad_s: FloatArray
    tob_nm: FloatArray
    counts: NDArray[np.int64]
    edges_rad_s: FloatArray
    dropped_first: int


def bin_tob(w: FloatArray, tob: FloatArray, n_bins: int = 100, drop_first: int = 1) -> BinnedCurve:
    """The paper's averaging: ``n_bins`` equal bit-speed intervals over [min, max], mean
    TOB per interval at the interval's mean speed, the first ``drop_first`` dropped."""
    w = np.asarray(w, float)
    tob = np.asarray(tob, float)
    if n_bins < 2 or not 0 <= drop_first < n_bins:
        raise CalibrationError(f"need n_bins >= 2 and 0 <= drop_first < n_bins, got {n_bins}, {drop_first}")
    lo, hi = float(w.min()), float(w.max())
    if not hi > lo:
        raise CalibrationError(f"bit speed is constant ({lo:.6g} rad/s): nothing to bin")
    edges = np.linspace(lo, hi, n_bins + 1)
    idx = np.clip(np.searchsorted(edges, w, side="right") - 1, 0, n_bins - 1)
    counts = np.bincount(idx, minlength=n_bins)
    sw = np.bincount(idx, weights=w, minlength=n_bins)
    st = np.bincount(idx, weights=tob, minlength=n_bins)
    sel = np.arange(n_bins) >= drop_first
    sel &= counts > 0
    return BinnedCurve(w_rad_s=sw[sel] / counts[sel], tob_nm=st[sel] / counts[sel], counts=counts[sel],
                       edges_rad_s=edges, dropped_first=drop_first)


@dataclass(frozen=True)
class DeterministicFit:
    """Result of Eq. 19: ``bitrock`` a0..a3, residuals of the binned TOB [N m]."""

    bitrock: BitRockParams
    bins: BinnedCurve
    wob_n: float
    r_bit_m: float
    residuals_nm: FloatArray
    residual_rms_nm: float
    residual_max_nm: float
    nfev: int
    starts: int
    status: int
    message: str

    def curve(self, w: FloatArray) -> FloatArray:
        """Fitted Tb(w) [N m] at this log's WOB."""
        return self.wob_n * self.r_bit_m * self.bitrock.a0 * friction_shape(np.asarray(w, float), self.bitrock)


#: Starting points of the fit: Table 2, then a spread over the Eq. 19 box.
_STARTS = ((0.2290, 0.4687, 8.0031, 4.2250), (0.3, 1.0, 2.0, 1.0), (0.5, 3.0, 10.0, 8.0), (1.0, 0.2, 1.0, 0.2))


def fit_bitrock(bins: BinnedCurve, wob_n: float, r_bit_m: float, *, max_nfev: int = 2000,
                min_bins: int = 8) -> DeterministicFit:
    """Bounded least squares of Eq. 19 on the interval means, from several starts (best kept)."""
    if bins.w_rad_s.size < min_bins:
        raise CalibrationError(f"only {bins.w_rad_s.size} non-empty bit-speed intervals after dropping the first "
                               f"(need at least {min_bins}) to fit a0..a3")
    scale = wob_n * r_bit_m
    w, y = bins.w_rad_s, bins.tob_nm / scale

    def resid(th: FloatArray) -> FloatArray:
        a0, a1, a2, a3 = th
        return a0 * (np.tanh(a1 * w) + a2 * w / (1.0 + a3 * w * w)) - y

    best = None
    nfev = 0
    for x0 in _STARTS:
        sol = least_squares(resid, np.array(x0), bounds=EQ19_BOUNDS, max_nfev=max_nfev, method="trf",
                            x_scale="jac", ftol=1e-12, xtol=1e-12, gtol=1e-12)
        nfev += int(sol.nfev)
        if sol.status > 0 and (best is None or sol.cost < best.cost):
            best = sol
    if best is None:
        raise CalibrationError(f"the bit-rock fit (Eq. 19) did not converge from any of {len(_STARTS)} starts "
                               f"within {max_nfev} evaluations each; the stick-slip log's TOB may not follow Eq. 5")
    p = BitRockParams(*(float(v) for v in best.x))
    res = best.fun * scale
    return DeterministicFit(bitrock=p, bins=bins, wob_n=float(wob_n), r_bit_m=float(r_bit_m), residuals_nm=res,
                            residual_rms_nm=float(np.sqrt(np.mean(res**2))), residual_max_nm=float(np.max(np.abs(res))),
                            nfev=nfev, starts=len(_STARTS), status=int(best.status), message=str(best.message))


# --------------------------------------------------------------------------- stochastic
def torque_ratio(w: FloatArray, tob: FloatArray, wob_n: float, r_bit_m: float, p: BitRockParams) -> FloatArray:
    """r(t) = T_exp / T_model with T_model = Eq. 28 at the measured bit speed."""
    model = wob_n * r_bit_m * p.a0 * friction_shape(np.asarray(w, float), p)
    if np.any(model <= 0):
        raise CalibrationError("the fitted bit-rock law gives zero torque at some logged bit speed "
                               "(the steady log's bit stops?); the steady log must rotate at ~Omega")
    return np.asarray(tob, float) / model


@dataclass(frozen=True)
class OUEstimate:
    """Closed-form OU MLE (Eq. 23-26) with asymptotic standard deviations."""

    kappa1: float  # [1/s]
    kappa2: float  # [1/sqrt(s)]
    beta1: float
    beta2: float
    beta3: float
    n_pairs: int
    dt_s: float
    kappa1_std: float
    kappa2_rel_std: float


def ou_mle(H: FloatArray, dt_s: float, pairs: NDArray[np.bool_] | None = None) -> OUEstimate:
    """Eq. 23-26 on the pairs (H[i-1], H[i]); ``pairs[i-1]`` False leaves pair i out
    (samples not spaced ``dt_s``). Standard deviations from the asymptotic variances
    Var(beta1) = (1 - beta1^2)/n and Var(beta3) = 2 beta3^2/n."""
    H = np.asarray(H, float)
    x, y = H[:-1], H[1:]
    if pairs is not None:
        x, y = x[pairs], y[pairs]
    n = x.size
    if n < 100:
        raise CalibrationError(f"only {n} evenly spaced sample pairs for the OU estimate (need at least 100)")
    sx, sy = x.sum() / n, y.sum() / n
    den = (x * x).sum() / n - sx * sx
    if not den > 0:
        raise CalibrationError("H_exp is constant: the steady log's TOB carries no fluctuation to fit")
    b1 = ((x * y).sum() / n - sx * sy) / den
    if not 0.0 < b1 < 1.0:
        raise CalibrationError(
            f"the OU fit (Eq. 24) gives beta1 = {b1:.4g}, outside (0, 1): the steady log's torque ratio is not a "
            f"mean-reverting process at this sampling ({dt_s:.4g} s); check the TOB topic and units")
    b2 = (y - b1 * x).sum() / n / (1.0 - b1)
    b3 = float(np.mean((y - b1 * x - b2 * (1.0 - b1)) ** 2))
    k1 = -math.log(b1) / dt_s
    k2 = math.sqrt(2.0 * k1 * b3 / (1.0 - b1 * b1))
    sd_b1 = math.sqrt((1.0 - b1 * b1) / n)
    g = 1.0 / (b1 * math.log(b1)) + 2.0 * b1 / (1.0 - b1 * b1)  # d log(kappa2^2) / d beta1
    rel_k2sq = math.sqrt((g * sd_b1) ** 2 + 2.0 / n)
    return OUEstimate(kappa1=k1, kappa2=k2, beta1=float(b1), beta2=float(b2), beta3=b3, n_pairs=int(n),
                      dt_s=float(dt_s), kappa1_std=sd_b1 / (b1 * dt_s), kappa2_rel_std=0.5 * rel_k2sq)


@dataclass(frozen=True)
class StochasticFit:
    """Result of the stochastic step (Eq. 20-32) and its h iteration."""

    params: StochasticParams
    h: float
    omega_rad_s: float
    ou: OUEstimate
    ratio: FloatArray  # r(t) [-]
    H_exp: FloatArray  # Eq. 32 with the final h [-]
    iterations: int
    history: tuple[tuple[float, float], ...]  # (nu1, nu2) after each pass
    nu1_std: float  # asymptotic 1-sigma [s^2/rad^2]
    nu2_std: float  # asymptotic 1-sigma [s/rad]

    @property
    def process(self) -> FloatArray:
        """(h + H_exp)^2 (Fig. 6)."""
        return (self.h + self.H_exp) ** 2


def fit_stochastic(log: LogData, bitrock: BitRockParams, r_bit_m: float, omega_rad_s: float, *,
                   rel_tol: float = 1e-3, max_iterations: int = 50) -> StochasticFit:
    """Eq. 28-32 and the OU MLE iterated on h until nu1 and nu2 change by < ``rel_tol``."""
    if not (math.isfinite(omega_rad_s) and omega_rad_s > 0):
        raise CalibrationError(f"nominal speed must be positive [rad/s], got {omega_rad_s!r}")
    r = torque_ratio(log.bit_speed_rad_s, log.tob_nm, log.wob_n, r_bit_m, bitrock)
    a0m = bitrock.a0 * float(np.mean(r))  # Eq. 31
    q = r * bitrock.a0 / a0m
    if np.any(q < 0):
        raise CalibrationError(f"{log.name}: {int(np.count_nonzero(q < 0))} samples have TOB of the opposite sign "
                               "to the model; (h + H_exp)^2 cannot be negative (check the TOB sign and units)")
    sq = np.sqrt(q)
    dt = log.dt_s
    pairs = np.abs(np.diff(log.t_s) - dt) <= 0.25 * dt
    h = 1.0  # first pass: H's variance unknown, start from h = 1 (no fluctuation)
    history: list[tuple[float, float]] = []
    for it in range(1, max_iterations + 1):
        H = sq - h
        ou = ou_mle(H, dt, pairs)
        nu1 = ou.kappa1 / omega_rad_s**2  # Eq. 27
        nu2 = ou.kappa2 / omega_rad_s
        history.append((nu1, nu2))
        var = nu2 * nu2 / (2.0 * nu1)
        if not var < 1.0:
            raise CalibrationError(
                f"the OU fit gives nu2 = {nu2:.4g} s/rad >= sqrt(2 nu1) = {math.sqrt(2 * nu1):.4g} s/rad "
                f"(variance of H {var:.3g} >= 1, h not real): the steady log's TOB scatter is too large for Eq. 14")
        h = math.sqrt(1.0 - var)
        if it > 1:
            p1, p2 = history[-2]
            if abs(nu1 - p1) <= rel_tol * abs(p1) and abs(nu2 - p2) <= rel_tol * abs(p2):
                break
    else:
        if len(history) < 2:
            why = "a single pass cannot show convergence (the change is measured from the second pass on)"
        else:
            p1, p2 = history[-2]
            why = f"last change of nu1/nu2 {100 * max(abs(nu1 - p1) / abs(p1), abs(nu2 - p2) / abs(p2)):.3g} %"
        raise CalibrationError(f"the stochastic fit (h iteration, Fig. 7) did not converge in {max_iterations} "
                               f"iteration(s): {why} (need < {100 * rel_tol:g} %)")
    try:
        params = StochasticParams(nu1=nu1, nu2=nu2, a0m=a0m)
    except Exception as err:  # ConfigError from validation
        raise CalibrationError(f"calibrated stochastic parameters are invalid: {err}") from err
    return StochasticFit(params=params, h=h, omega_rad_s=float(omega_rad_s), ou=ou, ratio=r, H_exp=sq - h,
                         iterations=it, history=tuple(history),
                         nu1_std=ou.kappa1_std / omega_rad_s**2, nu2_std=nu2 * ou.kappa2_rel_std)


# --------------------------------------------------------------------------- both
@dataclass(frozen=True)
class CalibrationResult:
    """Both steps, plus what the logs showed."""

    deterministic: DeterministicFit
    stochastic: StochasticFit
    omega_rad_s: float
    stick_slip: LogData
    steady: LogData
    severity_stick_slip: float
    severity_steady: float
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def rpm(self) -> float:
        return self.omega_rad_s * 30.0 / math.pi

    def to_params(self) -> dict[str, object]:
        """Flat ROS parameters: the real ones (a0..a3, nu1, nu2, a0m, stochastic) and
        metadata under ``calibration.*`` (never the twin's own operating point)."""
        b, s, d, st = self.deterministic.bitrock, self.stochastic.params, self.deterministic, self.stochastic
        return {
            "a0": b.a0, "a1": b.a1, "a2": b.a2, "a3": b.a3,
            "stochastic": True, "nu1": s.nu1, "nu2": s.nu2, "a0m": s.a0m,
            "calibration.rpm": self.rpm,
            "calibration.wob_kn_stick_slip": self.stick_slip.wob_n / 1e3,
            "calibration.wob_kn_steady": self.steady.wob_n / 1e3,
            "calibration.severity_stick_slip": self.severity_stick_slip,
            "calibration.severity_steady": self.severity_steady,
            "calibration.samples_stick_slip": self.stick_slip.n,
            "calibration.samples_steady": self.steady.n,
            "calibration.dropped_stick_slip": self.stick_slip.n_dropped,
            "calibration.dropped_steady": self.steady.n_dropped,
            "calibration.bins_used": int(d.bins.w_rad_s.size),
            "calibration.residual_rms_nm": d.residual_rms_nm,
            "calibration.residual_max_nm": d.residual_max_nm,
            "calibration.fit_nfev": d.nfev,
            "calibration.iterations": st.iterations,
            "calibration.h": st.h,
            "calibration.variance": s.variance,
            "calibration.nu1_std": st.nu1_std,
            "calibration.nu2_std": st.nu2_std,
            "calibration.h_mean_beta2": st.ou.beta2,
            "calibration.dt_s": st.ou.dt_s,
        }


def calibrate(stick_slip: LogData, steady: LogData, r_bit_m: float, *, omega_rad_s: float | None = None,
              n_bins: int = 100, drop_first: int = 1, max_nfev: int = 2000, rel_tol: float = 1e-3,
              max_iterations: int = 50) -> CalibrationResult:
    """Both calibration steps. ``omega_rad_s`` is the nominal (top-drive) speed; default
    the steady log's mean bit speed. Refuses a stick-slip log whose bit never sticks and
    a steady log whose bit does."""
    notes: list[str] = [*stick_slip.notes, *steady.notes]
    if omega_rad_s is None:
        omega_rad_s = float(np.mean(steady.bit_speed_rad_s))
        notes.append(f"nominal speed taken as the steady log's mean bit speed, {omega_rad_s * 30 / math.pi:.2f} rpm")
    if not (math.isfinite(omega_rad_s) and omega_rad_s > 0):
        raise CalibrationError(f"nominal speed must be positive, got {omega_rad_s!r} rad/s")
    sss_ss = log_severity(stick_slip.bit_speed_rad_s, omega_rad_s)
    sss_st = log_severity(steady.bit_speed_rad_s, omega_rad_s)
    rpm = omega_rad_s * 30 / math.pi
    if not _sticks(stick_slip.bit_speed_rad_s, omega_rad_s):
        lo = float(np.quantile(stick_slip.bit_speed_rad_s, 0.01))
        raise CalibrationError(
            f"{stick_slip.name}: no stick-slip in the stick-slip log (severity {sss_ss:.2f}; the bit never comes "
            f"below {lo * 30 / math.pi:.1f} rpm, need <= {STICK_FRACTION * rpm:.1f} rpm at {rpm:.1f} rpm nominal); "
            "the deterministic fit needs the full speed range of a stick-slip log")
    if _sticks(steady.bit_speed_rad_s, omega_rad_s):
        raise CalibrationError(
            f"{steady.name}: the steady log shows stick-slip (severity {sss_st:.2f}, the bit comes to rest); the "
            "stochastic step needs a log without stick-slip, where the bit turns at ~Omega")
    if sss_st > 0.3:
        notes.append(f"{steady.name}: severity {sss_st:.2f}: the bit speed swings widely, so the OU simplification "
                     "(w_b ~ Omega, Eq. 20) is rough; a steadier log gives better nu1, nu2")
    bins = bin_tob(stick_slip.bit_speed_rad_s, stick_slip.tob_nm, n_bins, drop_first)
    det = fit_bitrock(bins, stick_slip.wob_n, r_bit_m, max_nfev=max_nfev)
    sto = fit_stochastic(steady, det.bitrock, r_bit_m, omega_rad_s, rel_tol=rel_tol, max_iterations=max_iterations)
    return CalibrationResult(deterministic=det, stochastic=sto, omega_rad_s=float(omega_rad_s), stick_slip=stick_slip,
                             steady=steady, severity_stick_slip=sss_ss, severity_steady=sss_st, notes=tuple(notes))


def bit_speed_stats(w: FloatArray, omega_rad_s: float) -> dict[str, float]:
    """Severity (plain max/min, Eq. 33) and bit-speed statistics [rpm] of one series."""
    w = np.asarray(w, float)
    k = 30.0 / math.pi
    return {
        "severity": float((w.max() - w.min()) / (2.0 * omega_rad_s)),
        "mean_rpm": float(w.mean() * k),
        "std_rpm": float(w.std() * k),
        "min_rpm": float(w.min() * k),
        "max_rpm": float(w.max() * k),
        "stick_fraction": float(np.mean(w < STICK_FRACTION * omega_rad_s)),
    }


# --------------------------------------------------------------------------- validation
@dataclass(frozen=True)
class ValidationRun:
    """The calibrated twin simulated at one log's operating point, next to the log.

    ``twin_stats`` are the means over ``realizations`` seeded runs (one realization's
    bit-speed spread scatters by tens of percent), ``twin_stats_std`` their spread.
    """

    name: str
    rpm: float
    wob_kn: float
    duration_s: float
    realizations: int
    log_stats: dict[str, float]
    twin_stats: dict[str, float]
    twin_stats_std: dict[str, float]
    t_s: FloatArray  # the twin's sample times [s]
    w_bit_rad_s: FloatArray  # the twin's bit speed [rad/s], shape (realizations, samples)


def validation_runs(result: CalibrationResult, base_params: dict[str, object] | None = None, *,
                    which: tuple[str, ...] = ("stick_slip", "steady"), duration_s: float | None = None,
                    seed: int = 0, realizations: int = 3) -> tuple[ValidationRun, ...]:
    """Simulate the calibrated (stochastic) twin at each log's nominal speed and mean WOB
    with the paper's continuous controller, sampled at the log's rate, as long as the log
    (or ``duration_s``): one deterministic spin-up run, then ``realizations`` stochastic
    runs from its end state (the paper's start) with seeds ``seed, seed + 1, ...``."""
    from dataclasses import replace

    from ..config import twin_config
    from .simulate import simulate

    if realizations < 1:
        raise CalibrationError(f"need at least one validation realization, got {realizations}")
    out = []
    for key in which:
        log: LogData = getattr(result, key)
        params = dict(base_params or {})
        params.update({k: v for k, v in result.to_params().items() if not k.startswith("calibration.")})
        params.update({"set_speed_rpm": result.rpm, "wob_kn": log.wob_n / 1e3})
        cfg = twin_config(params, continuous=True)
        dur = float(duration_s if duration_s is not None else log.duration_s)
        dt_rec = max(cfg.dt_s, round(log.dt_s / cfg.dt_s) * cfg.dt_s)
        x0 = simulate(replace(cfg, stochastic=None), dur, start="spinup", record_period_s=dt_rec).x_final
        sims = [simulate(cfg, dur, x0=x0, seed=seed + k, record_period_s=dt_rec) for k in range(realizations)]
        stats = [bit_speed_stats(sm.w_bit, result.omega_rad_s) for sm in sims]
        out.append(ValidationRun(
            name=log.name, rpm=result.rpm, wob_kn=log.wob_n / 1e3, duration_s=dur, realizations=realizations,
            log_stats=bit_speed_stats(log.bit_speed_rad_s, result.omega_rad_s),
            twin_stats={k: float(np.mean([st[k] for st in stats])) for k in stats[0]},
            twin_stats_std={k: float(np.std([st[k] for st in stats])) for k in stats[0]},
            t_s=sims[0].t, w_bit_rad_s=np.stack([sm.w_bit for sm in sims])))
    return tuple(out)
