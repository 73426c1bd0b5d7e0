"""Log conditioning: check, align, window, sign and sanity-check one log (pure numpy).

Everything a user's data can get wrong before any fit: time stamps (backwards, jitter,
a time unit slip that makes the sample rate absurd), NaN/inf, bit speed and TOB that
cannot be paired, the time windows, the sign convention (clockwise-negative rigs, a TOB
sensor that counts the other way), and the log's bit-speed statistics and spectral
stick-slip period. All inputs are SI: time [s], bit speed [rad/s], torque [N m], WOB [N].
Every failure raises :class:`~drill_twin.errors.CalibrationError` with a message that
says what was found and how to fix it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import CalibrationError
from .text import fmt_torque

__all__ = [
    "MIN_SAMPLES",
    "STICK_FRACTION",
    "NanPolicy",
    "Sign",
    "LogData",
    "prepare_log",
    "align_to",
    "apply_sign",
    "parse_window",
    "log_severity",
    "sticks",
    "bit_speed_stats",
    "stick_slip_period_s",
    "RATE_MAX_HZ",
]

#: Fewest valid samples a log must have (10 s at the DMM's 50 Hz).
MIN_SAMPLES = 500
#: The bit "sticks" when it comes within this fraction of Omega of rest.
STICK_FRACTION = 0.1
#: A log whose samples come faster than this is a time-unit slip, not a sensor.
RATE_MAX_HZ = 100e3
#: Below this a log's rate is suspicious (time in ms read as s gives 1 Hz from a 1 kHz DAQ).
RATE_MIN_HZ = 5.0

NanPolicy = Literal["refuse", "skip"]
Sign = Literal["auto", "+1", "-1"]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LogData:
    """One log, aligned and cleaned: equal-length SI arrays on the TOB time stamps.

    ``t_s`` [s] strictly increasing, ``bit_speed_rad_s`` [rad/s], ``tob_nm`` [N m];
    ``wob_n`` [N] is the log's mean weight on bit; ``n_dropped`` counts the TOB stamps
    left out (NaN/inf under ``nan="skip"``, or outside the bit-speed/WOB span), not
    counting those skipped at the start or outside the window on purpose. ``window_s``
    is the (start, end) kept, in seconds from the log's first sample; ``sign`` the factor
    speed and TOB were multiplied by (-1 for a clockwise-negative log).
    """

    name: str
    t_s: FloatArray
    bit_speed_rad_s: FloatArray
    tob_nm: FloatArray
    wob_n: float
    n_dropped: int = 0
    notes: tuple[str, ...] = ()
    window_s: tuple[float, float] | None = None
    sign: float = 1.0
    warnings: tuple[str, ...] = ()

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

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.dt_s


def parse_window(text: str | None, what: str = "window") -> tuple[float, float] | None:
    """``'A:B'`` (seconds from the log's start; either side may be empty) -> (A, B)."""
    if text is None:
        return None
    parts = str(text).split(":")
    if len(parts) != 2:
        raise CalibrationError(f"{what} {text!r}: give START:END in seconds from the log's start, e.g. 5:25")
    try:
        a = float(parts[0]) if parts[0].strip() else 0.0
        b = float(parts[1]) if parts[1].strip() else math.inf
    except ValueError:
        raise CalibrationError(f"{what} {text!r}: START and END must be numbers of seconds, e.g. 5:25") from None
    if not (math.isfinite(a) and a >= 0 and b > a and not math.isnan(b)):
        raise CalibrationError(f"{what} {text!r}: need 0 <= START < END [s]")
    return (a, b)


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


def _check_rate(name: str, what: str, t: FloatArray) -> str | None:
    """Refuse a time axis whose rate is absurd (a time-unit slip); warn when it is suspicious."""
    span = float(t[-1] - t[0]) if t.size else 0.0
    n = t.size
    if n > 1 and not span > 0:
        raise CalibrationError(
            f"{name}: {n} {what} samples span 0.0 s: the time column's unit is wrong (times in ms or us read as "
            "s? give the right --time-unit to 'bag import'), or give --sample-rate-hz")
    rate = (n - 1) / span if span > 0 else 0.0
    if rate > RATE_MAX_HZ:
        raise CalibrationError(
            f"{name}: {n} {what} samples in {span:.3g} s is {rate:.3g} Hz, faster than any drilling sensor: the time "
            f"unit is wrong (e.g. ms read as s shrinks time 1000x; give the right --time-unit to 'bag import') or give "
            "--sample-rate-hz")
    if 0 < rate < RATE_MIN_HZ:
        return (f"{name}: {what} is sampled at {rate:.3g} Hz over {span:.4g} s: if the log's time column was in ms "
                f"read as s, the true rate is {rate * 1e3:.3g} Hz over {span / 1e3:.4g} s (re-import with "
                "--time-unit ms)")
    return None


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
                min_samples: int = MIN_SAMPLES, rate_hz: float | None = None, skip_s: float = 0.0,
                window_s: tuple[float, float] | None = None, sign: Sign | float = "auto",
                tob_sign: float = 1.0) -> LogData:
    """Check, align, window and sign-condition one log (SI inputs, time in seconds).

    Time must never go backwards, and a rate above 100 kHz (or all stamps equal) is a
    time-unit slip and refused. Sample times: with ``rate_hz``, sample i of bit speed and
    TOB (paired by index; equal counts needed) is at i / rate_hz; without it, the stamps
    themselves when they are a clean sampling clock, else index pairing at the mean rate,
    with a note. Bit speed (and a logged WOB) are brought onto the TOB time stamps. The
    first ``skip_s`` seconds are left out, and with ``window_s = (A, B)`` only A <= t < B
    (seconds from the first TOB sample) is kept. NaN/inf samples are counted per series;
    ``nan="refuse"`` raises, ``nan="skip"`` drops them. The WOB is either the constant
    ``wob_n`` or the mean of the logged WOB series (over the window). ``tob_sign`` (+1/-1)
    multiplies the TOB first (a torque sensor that counts the other way), then ``sign``
    (see :func:`apply_sign`) speed and TOB together.
    """
    if nan not in ("refuse", "skip"):
        raise CalibrationError(f"nan policy must be 'refuse' or 'skip', got {nan!r}")
    series = {"bit speed": (np.asarray(t_bit_s, float), np.asarray(bit_speed_rad_s, float)),
              "TOB": (np.asarray(t_tob_s, float), np.asarray(tob_nm, float) * float(tob_sign))}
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
    warnings: list[str] = []
    if rate_hz is None:
        for what in ("bit speed", "TOB"):
            w_ = _check_rate(name, what, series[what][0])
            if w_ and w_ not in warnings:
                warnings.append(w_)
                break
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
    rel = t_ref - t_ref[0]
    want = rel >= skip_s
    span = float(rel[-1]) if rel.size else 0.0
    if window_s is not None:
        a, b = window_s
        if a >= span:
            raise CalibrationError(f"{name}: window {a:g}:{b:g} s starts after the log ends (the log is "
                                   f"{span:.4g} s long); give START:END within 0:{span:.4g}")
        want &= (rel >= a) & (rel < b)
    n_outside = int(np.count_nonzero(keep & ~want))
    keep &= want
    n_keep = int(np.count_nonzero(keep))
    if n_keep < min_samples:
        where = "" if window_s is None else f" in the window {window_s[0]:g}:{window_s[1]:g} s"
        raise CalibrationError(
            f"{name}: too few usable samples{where}: {n_keep} where bit speed, TOB{' and WOB' if 'WOB' in series else ''} "
            f"overlap and are finite (need at least {min_samples})")
    if "WOB" in series:
        wob_n = float(np.mean(wob_al[keep]))
        if not wob_n > 0:
            raise CalibrationError(f"{name}: the logged WOB averages {wob_n:.6g} N; it must be positive")
    n_dropped = int(tob.size - n_keep - n_outside)
    kept_window = None
    if window_s is not None:
        kept_window = (float(window_s[0]), float(min(window_s[1], span)))
    log = LogData(name=name, t_s=t_ref[keep], bit_speed_rad_s=w[keep], tob_nm=tob[keep], wob_n=float(wob_n),
                  n_dropped=n_dropped, notes=tuple(notes), window_s=kept_window, warnings=tuple(warnings))
    if log.duration_s < 5.0:
        log = replace(log, warnings=log.warnings + (
            f"{name}: only {log.duration_s:.3g} s of log: a few stick-slip cycles (or a few seconds of steady "
            "rotation) are the least a fit needs; check the window and the time unit",))
    return apply_sign(log, sign)


def apply_sign(log: LogData, sign: Sign | float = "auto") -> LogData:
    """Bring the log to the twin's convention (bit speed positive while drilling).

    ``auto``: a log whose bit speed is mostly negative (mean < 0: a clockwise-negative rig;
    the mean, not the median, since a stick-slip log may be stuck most of the time at a
    noisy zero) is flipped, speed and TOB together, with a note; ``+1`` / ``-1`` multiply both.
    Then, while the bit turns (speed above a fifth of its 90th percentile), the mean TOB
    must have the speed's sign; opposite signs raise an error whose message says "sign".
    """
    s = str(sign)
    if s not in ("auto", "+1", "-1", "1", "1.0", "-1.0"):
        raise CalibrationError(f"--sign must be auto, +1 or -1, got {sign!r}")
    w, tob = log.bit_speed_rad_s, log.tob_nm
    mean = float(np.mean(w))
    notes = list(log.notes)
    if s == "auto":
        k = -1.0 if mean < 0 else 1.0
        if k < 0:
            notes.append(f"{log.name}: bit speed mostly negative (mean {mean * 30 / math.pi:.3g} rpm): taken as a "
                         "clockwise-negative log; speed and TOB flipped together (--sign -1; --sign +1 keeps them)")
    else:
        k = float(s)
    w, tob = w * k, tob * k
    if float(np.mean(w)) <= 0:
        raise CalibrationError(
            f"{log.name}: the bit speed is mostly negative or zero after --sign {s} (mean "
            f"{float(np.mean(w)) * 30 / math.pi:.3g} rpm): wrong sign (use --sign auto or -1), or the bit never turns")
    turning = w > 0.2 * float(np.quantile(w, 0.9))
    mean_tob = float(np.mean(tob[turning])) if turning.any() else float(np.mean(tob))
    if not mean_tob > 0:
        raise CalibrationError(
            f"{log.name}: bit speed and TOB have opposite signs (mean TOB {fmt_torque(mean_tob)} while the bit turns "
            f"at a mean {float(np.mean(w[turning])) * 30 / math.pi:.3g} rpm): the torque sensor's sign convention "
            "differs from the speed sensor's; flip the TOB with --tob-sign -1 (speed and TOB both negative is fine: "
            "--sign auto flips them together)")
    if np.mean(tob < 0) > 0.05:
        notes.append(f"{log.name}: {100 * np.mean(tob < 0):.1f} % of the TOB samples are negative (sensor noise or "
                     "back-spin); they are kept")
    return replace(log, bit_speed_rad_s=w, tob_nm=tob, sign=log.sign * k, notes=tuple(notes))


def log_severity(w: FloatArray, omega: float) -> float:
    """SSS of a log (Eq. 33) from the 0.1 / 99.9 % bit-speed quantiles (robust to spikes)."""
    lo, hi = np.quantile(w, [0.001, 0.999])
    return float((hi - lo) / (2.0 * omega))


def sticks(w: FloatArray, omega: float) -> bool:
    """The bit comes within STICK_FRACTION of Omega of rest in at least 1 % of the samples."""
    return bool(np.quantile(w, 0.01) <= STICK_FRACTION * omega)


def stick_slip_period_s(w: FloatArray, dt_s: float) -> float:
    """Period [s] of the bit speed's spectral peak (Hann periodogram of the whole series,
    mean removed, parabolic interpolation of the peak); NaN when there is no peak above
    the lowest resolved frequencies (a series of under ~3 periods)."""
    from scipy.signal import periodogram

    x = np.asarray(w, float)
    if x.size < 16 or not np.ptp(x) > 0:
        return math.nan
    f, p = periodogram(x - x.mean(), fs=1.0 / dt_s, window="hann", detrend="linear")
    lo = 3  # skip DC and the two lowest bins (trend leakage)
    if p.size <= lo + 2:
        return math.nan
    k = lo + int(np.argmax(p[lo:]))
    if k >= p.size - 1:
        return math.nan
    a, b, c = np.log(p[k - 1:k + 2] + 1e-300)
    den = a - 2 * b + c
    off = 0.5 * (a - c) / den if den != 0 else 0.0
    fk = f[k] + float(np.clip(off, -0.5, 0.5)) * (f[1] - f[0])
    return float(1.0 / fk) if fk > 0 else math.nan


def bit_speed_stats(w: FloatArray, omega_rad_s: float, dt_s: float | None = None) -> dict[str, float]:
    """Severity (plain max/min, Eq. 33), bit-speed statistics [rpm], time stuck and (with
    ``dt_s``) the stick-slip period [s] from the spectral peak."""
    w = np.asarray(w, float)
    k = 30.0 / math.pi
    out = {
        "severity": float((w.max() - w.min()) / (2.0 * omega_rad_s)),
        "mean_rpm": float(w.mean() * k),
        "std_rpm": float(w.std() * k),
        "min_rpm": float(w.min() * k),
        "max_rpm": float(w.max() * k),
        "stick_fraction": float(np.mean(w < STICK_FRACTION * omega_rad_s)),
    }
    if dt_s is not None:
        out["period_s"] = stick_slip_period_s(w, dt_s)
    return out
