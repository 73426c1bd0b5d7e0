"""The coupled-process fit (Eq. 20-32).

r(t) = T_exp / T_model, the steady log's level m = mean(r) (Eq. 31),
H_exp = sqrt(r / m) - h (Eq. 32), and the closed-form exact-discretisation OU estimate
(Eq. 23-26): beta1 = exp(-kappa1 Delta) is estimated, so on a true OU process the result
does not depend on the sampling interval Delta. It is checked: the fit is repeated on
the log decimated 2x and 4x (every 2nd / 4th sample, which is still OU), and the
empirical autocorrelation of H is compared with exp(-kappa1 tau). Estimates that move
with the rate by more than their uncertainty, or an autocorrelation that departs from
the exponential (e.g. oscillates), mean the fluctuation is not Ornstein-Uhlenbeck-like;
:attr:`StochasticFit.ou_check` carries the figures and the warning text.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..config import BitRockParams, StochasticParams
from ..errors import CalibrationError
from ..core.bitrock import bit_torque
from .conditioning import LogData

__all__ = [
    "OUEstimate",
    "OUCheck",
    "StochasticFit",
    "torque_ratio",
    "ou_mle",
    "acf",
    "fit_stochastic",
]

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- stochastic
def torque_ratio(w: FloatArray, tob: FloatArray, wob_n: float, r_bit_m: float, p: BitRockParams) -> FloatArray:
    """r(t) = T_exp / T_model with T_model the fitted law at the measured bit speed (Eq. 28)."""
    model = np.asarray(bit_torque(np.asarray(w, float), wob_n, r_bit_m, p))
    if np.any(model <= 0):
        raise CalibrationError("the fitted bit-rock law gives zero or negative torque at some logged bit speed "
                               "(the steady log's bit stops?); the steady window must rotate at ~Omega")
    return np.asarray(tob, float) / model


@dataclass(frozen=True)
class OUEstimate:
    """Closed-form exact-discretisation OU MLE (Eq. 23-26) with asymptotic standard deviations."""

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
    Var(beta1) = (1 - beta1^2)/n and Var(beta3) = 2 beta3^2/n (their coverage is checked
    on synthetic OU logs in test_calibration_ou)."""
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
            f"mean-reverting process at this sampling ({dt_s:.4g} s); check the TOB topic and units, or fit at "
            "another rate (--decimate-hz)")
    b2 = (y - b1 * x).sum() / n / (1.0 - b1)
    b3 = float(np.mean((y - b1 * x - b2 * (1.0 - b1)) ** 2))
    k1 = -math.log(b1) / dt_s
    k2 = math.sqrt(2.0 * k1 * b3 / (1.0 - b1 * b1))
    sd_b1 = math.sqrt((1.0 - b1 * b1) / n)
    g = 1.0 / (b1 * math.log(b1)) + 2.0 * b1 / (1.0 - b1 * b1)  # d log(kappa2^2) / d beta1
    rel_k2sq = math.sqrt((g * sd_b1) ** 2 + 2.0 / n)
    return OUEstimate(kappa1=k1, kappa2=k2, beta1=float(b1), beta2=float(b2), beta3=b3, n_pairs=int(n),
                      dt_s=float(dt_s), kappa1_std=sd_b1 / (b1 * dt_s), kappa2_rel_std=0.5 * rel_k2sq)


def acf(x: FloatArray, max_lag: int) -> FloatArray:
    """Empirical autocorrelation of ``x`` at lags 0..max_lag (FFT, biased estimator)."""
    x = np.asarray(x, float) - float(np.mean(x))
    n = x.size
    m = 1 << int(math.ceil(math.log2(2 * n)))
    f = np.fft.rfft(x, m)
    r = np.fft.irfft(f * np.conj(f), m)[: max_lag + 1]
    return r / r[0] if r[0] > 0 else np.zeros(max_lag + 1)


@dataclass(frozen=True)
class OUCheck:
    """Is the fluctuation Ornstein-Uhlenbeck-like? Estimates at 1x, 2x, 4x decimation and
    the autocorrelation of H against exp(-kappa1 tau).

    ``factors`` the decimations, ``nu1``/``nu2`` and ``nu1_std``/``nu2_std`` per factor,
    ``lags_s``/``acf_log``/``acf_model`` the autocorrelation (empirical and fitted),
    ``acf_max_dev`` the largest |difference|, ``acf_min`` the empirical minimum,
    ``ou_like`` the verdict and ``warning`` the text when it is not. ``inconclusive``: no
    coarser rate could be refitted (too few samples there, or the correlation over one
    coarse step lost in its noise), so the rate independence was not checked: then
    ``ou_like`` is False and ``warning`` says why (never "consistent").
    """

    factors: tuple[int, ...]
    nu1: tuple[float, ...]
    nu2: tuple[float, ...]
    nu1_std: tuple[float, ...]
    nu2_std: tuple[float, ...]
    lags_s: FloatArray
    acf_log: FloatArray
    acf_model: FloatArray
    acf_max_dev: float
    acf_min: float
    ou_like: bool
    warning: str = ""
    inconclusive: bool = False

    @property
    def spread(self) -> tuple[float, float]:
        """max/min - 1 of nu1 and of nu2 over the decimations."""
        return (max(self.nu1) / min(self.nu1) - 1.0, max(self.nu2) / min(self.nu2) - 1.0)


@dataclass(frozen=True)
class StochasticFit:
    """Result of the stochastic step (Eq. 20-32), its h iteration and the OU check.

    ``level`` is the steady log's mean torque ratio m (Eq. 31: a0m = a0 m; the other
    laws' level coefficients are scaled by m), ``decimation`` the factor the fit used.
    """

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
    level: float = 1.0
    decimation: int = 1
    ou_check: OUCheck | None = None
    t_s: FloatArray = field(default_factory=lambda: np.zeros(0))

    @property
    def process(self) -> FloatArray:
        """(h + H_exp)^2 (Fig. 6)."""
        return (self.h + self.H_exp) ** 2


def _nu_at(sq: FloatArray, t: FloatArray, dt: float, k: int, omega: float, rel_tol: float,
           max_iterations: int) -> tuple[OUEstimate, float, float, float, int, list[tuple[float, float]]]:
    """The h iteration on every k-th sample: (ou, nu1, nu2, h, iterations, history)."""
    s, ts = sq[::k], t[::k]
    dtk = dt * k
    pairs = np.abs(np.diff(ts) - dtk) <= 0.25 * dtk
    h = 1.0  # first pass: H's variance unknown, start from h = 1 (no fluctuation)
    history: list[tuple[float, float]] = []
    for it in range(1, max_iterations + 1):
        ou = ou_mle(s - h, dtk, pairs)
        nu1 = ou.kappa1 / omega**2  # Eq. 27
        nu2 = ou.kappa2 / omega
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
                return ou, nu1, nu2, h, it, history
    if len(history) < 2:
        why = "a single pass cannot show convergence (the change is measured from the second pass on)"
    else:
        p1, p2 = history[-2]
        why = f"last change of nu1/nu2 {100 * max(abs(nu1 - p1) / abs(p1), abs(nu2 - p2) / abs(p2)):.3g} %"
    raise CalibrationError(f"the stochastic fit (h iteration, Fig. 7) did not converge in {max_iterations} "
                           f"iteration(s): {why} (need < {100 * rel_tol:g} %)")


def _ou_check(sq: FloatArray, t: FloatArray, dt: float, k0: int, omega: float, base: tuple[OUEstimate, float, float, float],
              rel_tol: float, max_iterations: int) -> OUCheck:
    ou0, nu1_0, nu2_0, h0 = base
    dtk_0 = dt * k0
    factors, nu1s, nu2s, s1, s2 = [1], [nu1_0], [nu2_0], [ou0.kappa1_std / omega**2], [nu2_0 * ou0.kappa2_rel_std]
    skipped: list[str] = []
    for f in (2, 4):
        try:
            ou, nu1, nu2, _h, _it, _hist = _nu_at(sq, t, dt, k0 * f, omega, rel_tol, max_iterations)
        except CalibrationError:
            # too few pairs, or not mean-reverting at that rate: judged by what remains
            skipped.append(f"{f}x: {sq[::k0 * f].size} samples at {1.0 / (dt * k0 * f):.4g} Hz are too few to refit")
            continue
        if ou.beta1 < 4.0 * math.sqrt((1.0 - ou.beta1**2) / ou.n_pairs):
            # the correlation over one coarse step is lost in its noise: this rate cannot resolve kappa1
            skipped.append(f"{f}x: {ou.n_pairs} pairs at {1.0 / (dt * k0 * f):.4g} Hz are too few to resolve the "
                           "correlation over one step")
            continue
        factors.append(f)
        nu1s.append(nu1)
        nu2s.append(nu2)
        s1.append(ou.kappa1_std / omega**2)
        s2.append(nu2 * ou.kappa2_rel_std)
    H = sq[::k0] - h0
    dtk = dt * k0
    tau_c = 1.0 / ou0.kappa1
    # out to 5 correlation times, and at least 2 s (an oscillating fluctuation shows there)
    max_lag = int(min(H.size // 10, max(10, math.ceil(max(5 * tau_c, 2.0) / dtk))))
    r = acf(H, max_lag)
    lags = np.arange(max_lag + 1) * dtk
    model = np.exp(-ou0.kappa1 * lags)
    # Bartlett's variance of a sample autocorrelation of an AR(1) (= sampled OU) process at lag k:
    # ((1 + b^2)(1 - b^2k)/(1 - b^2) - 2k b^2k) / n; a deviation beyond 4 of its sigma + 0.05 at any
    # lag is not OU (short lags are tight, long lags of a slow process loose)
    b = min(ou0.beta1, 1.0 - 1e-12)
    k = np.arange(max_lag + 1, dtype=float)
    b2k = b ** (2 * k)
    var = np.maximum(((1 + b * b) * (1 - b2k) / (1 - b * b) - 2 * k * b2k) / H.size, 0.0)
    thr = 4.0 * np.sqrt(var) + 0.05
    excess = np.abs(r - model) - thr
    dev = float(np.max(np.abs(r - model)))
    rmin = float(np.min(r))
    acf_bad = bool(np.any(excess > 0))
    oscillates = bool(np.any((r < 0) & (r < -thr)))
    moved = []
    for i, f in enumerate(factors[1:], start=1):
        for nm, vals, sds in (("nu1", nu1s, s1), ("nu2", nu2s, s2)):
            d = abs(vals[i] - vals[0])
            if d > 3.0 * math.hypot(sds[i], sds[0]) and d > 0.10 * vals[0]:
                moved.append(f"{nm} at {f}x")
    inconclusive = len(factors) == 1 and not acf_bad
    ou_like = not moved and not acf_bad and not inconclusive
    text = ""
    if inconclusive:
        text = (f"the OU check is inconclusive: it refits nu1, nu2 at 2x and 4x decimation, and here "
                f"{'; '.join(skipped)} ({sq[::k0].size} samples at {1.0 / dtk_0:.4g} Hz in all), so whether they "
                "depend on the logging rate is not known: the fluctuation may not be Ornstein-Uhlenbeck-like "
                "(give a longer steady window or log faster)")
    elif not ou_like:
        if len(factors) > 1:
            parts = [f"nu1 = {' / '.join(f'{v:.4g}' for v in nu1s)} s^2/rad^2 and nu2 = "
                     f"{' / '.join(f'{v:.4g}' for v in nu2s)} s/rad at {' / '.join(f'{f}x' for f in factors)} "
                     f"decimation (spread {100 * (max(nu1s) / min(nu1s) - 1):.0f} % and "
                     f"{100 * (max(nu2s) / min(nu2s) - 1):.0f} %)"]
        else:
            parts = [f"nu1 = {nu1s[0]:.4g} s^2/rad^2 and nu2 = {nu2s[0]:.4g} s/rad (2x and 4x decimation are too coarse "
                     "to resolve the correlation time, so no spread)"]
        if acf_bad:
            parts.append(f"the autocorrelation of H departs from exp(-kappa1 tau) by up to {dev:.2f}"
                         + (f" and dips to {rmin:.2f} (it oscillates)" if oscillates else ""))
        text = ("the torque fluctuation is not Ornstein-Uhlenbeck-like: " + "; ".join(parts)
                + "; nu1, nu2 depend on the logging rate and their +- understate the uncertainty "
                "(choose the rate with --decimate-hz; see acf.png in --report)")
    return OUCheck(factors=tuple(factors), nu1=tuple(nu1s), nu2=tuple(nu2s), nu1_std=tuple(s1), nu2_std=tuple(s2),
                   lags_s=lags, acf_log=r, acf_model=model, acf_max_dev=dev, acf_min=rmin, ou_like=ou_like,
                   warning=text, inconclusive=inconclusive)


def fit_stochastic(log: LogData, bitrock: BitRockParams, r_bit_m: float, omega_rad_s: float, *,
                   rel_tol: float = 1e-3, max_iterations: int = 50, decimate: int = 1,
                   check: bool = True) -> StochasticFit:
    """Eq. 28-32 and the OU MLE iterated on h until nu1 and nu2 change by < ``rel_tol``,
    on every ``decimate``-th sample; with ``check`` the OU check (:class:`OUCheck`) too."""
    if not (math.isfinite(omega_rad_s) and omega_rad_s > 0):
        raise CalibrationError(f"nominal speed must be positive [rad/s], got {omega_rad_s!r}")
    if decimate < 1:
        raise CalibrationError(f"decimation must be a whole number >= 1, got {decimate}")
    r = torque_ratio(log.bit_speed_rad_s, log.tob_nm, log.wob_n, r_bit_m, bitrock)
    m = float(np.mean(r))  # Eq. 31: a0m = a0 m
    if not m > 0:
        raise CalibrationError(f"{log.name}: the steady window's TOB averages {m:.3g} times the model (not positive): "
                               "check the TOB sign (--sign, --tob-sign) and units")
    q = r / m
    if np.any(q < 0):
        raise CalibrationError(f"{log.name}: {int(np.count_nonzero(q < 0))} samples have TOB of the opposite sign "
                               "to the model; (h + H_exp)^2 cannot be negative (check the TOB sign and units)")
    sq = np.sqrt(q)
    dt = log.dt_s
    ou, nu1, nu2, h, it, history = _nu_at(sq, log.t_s, dt, decimate, omega_rad_s, rel_tol, max_iterations)
    a0m = bitrock.a0 * m if bitrock.law == "eq5" else m
    try:
        params = StochasticParams(nu1=nu1, nu2=nu2, a0m=a0m)
    except Exception as err:  # ConfigError from validation
        raise CalibrationError(f"calibrated stochastic parameters are invalid: {err}") from err
    chk = _ou_check(sq, log.t_s, dt, decimate, omega_rad_s, (ou, nu1, nu2, h), rel_tol, max_iterations) if check else None
    return StochasticFit(params=params, h=h, omega_rad_s=float(omega_rad_s), ou=ou, ratio=r, H_exp=sq - h,
                         iterations=it, history=tuple(history), nu1_std=ou.kappa1_std / omega_rad_s**2,
                         nu2_std=nu2 * ou.kappa2_rel_std, level=m, decimation=int(decimate), ou_check=chk,
                         t_s=log.t_s)
