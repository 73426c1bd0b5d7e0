"""The two fits: the bit-rock law (Eq. 19 and its siblings) and the coupled process (Eq. 20-32).

**Bit-rock law.** The stick-slip log's TOB is averaged over 100 equal bit-speed intervals
(the paper's Eq. 19 binning, first interval dropped) and each candidate law of
:mod:`drill_twin.core.bitrock` (``eq5``, ``stribeck``, ``linear``) is fitted to the
interval means by a deterministic global search (``scipy.optimize.differential_evolution``
with a fixed seed over the law's search box ``LAW_BOUNDS``, then a bounded least-squares
polish). The law itself is never written here: the fit evaluates
:func:`drill_twin.core.bitrock.bit_torque`, the compiled law the simulator runs. Laws are
compared by AIC and BIC on the interval means (Gaussian residuals; ``k`` the law's
coefficient count). A fit is *honest* when no coefficient ends on its search box and the
relative RMS residual (RMS / mean |TOB| of the intervals) is under a threshold; otherwise
:class:`LawFit.problems` says which coefficient, which bound and the likely cause.

**Coupled process.** r(t) = T_exp / T_model, the steady log's level m = mean(r) (Eq. 31),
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
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import differential_evolution, least_squares

from ...config import BitRockParams, StochasticParams
from ...errors import CalibrationError
from ..bitrock import LAW_BOUNDS, LAW_COEFFS, LAWS, bit_torque
from .conditioning import LogData

__all__ = [
    "EQ19_BOUNDS",
    "LEVEL_COEFFS",
    "ZERO_OK",
    "MAX_RMS",
    "BinnedCurve",
    "LawFit",
    "DeterministicFit",
    "OUEstimate",
    "OUCheck",
    "StochasticFit",
    "bin_tob",
    "fit_law",
    "fit_bitrock",
    "select_law",
    "scale_level",
    "torque_ratio",
    "ou_mle",
    "acf",
    "fit_stochastic",
]

#: Eq. 19: 0 <= a0 <= 10, 0 <= a1 <= 5, 0 <= a2 <= 15, 0 <= a3 <= 10.
EQ19_BOUNDS: tuple[tuple[float, float, float, float], tuple[float, float, float, float]] = (
    tuple(b[0] for b in LAW_BOUNDS["eq5"]),  # type: ignore[assignment]
    tuple(b[1] for b in LAW_BOUNDS["eq5"]),  # type: ignore[assignment]
)
#: The coefficients that scale each law's torque as a whole (Tb(p scaled by m) = m Tb(p)):
#: Eq. 31's level ratio multiplies them (test_calibration_core checks the homogeneity
#: against bit_torque itself).
LEVEL_COEFFS: dict[str, tuple[str, ...]] = {
    "eq5": ("a0",),
    "stribeck": ("mu_s", "mu_c", "viscous_s_rad"),
    "linear": ("mu_s", "gamma_s_rad", "mu_min"),
}
#: Coefficients for which ending on the lower bound 0 is a finding (the term is absent), not a failure.
ZERO_OK = frozenset({"viscous_s_rad", "mu_min"})
#: Default ceiling of the relative RMS residual of an honest fit.
MAX_RMS = 0.15
#: The level coefficient of each law (the one a unit slip drives to its bound).
_LEVEL = {"eq5": "a0", "stribeck": "mu_s", "linear": "mu_s"}

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- binning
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


def bin_tob(w: FloatArray, tob: FloatArray, n_bins: int = 100, drop_first: int = 1,
            min_speed_rad_s: float = 0.0) -> BinnedCurve:
    """The paper's averaging: ``n_bins`` equal bit-speed intervals over [min, max], mean
    TOB per interval at the interval's mean speed, the first ``drop_first`` dropped, and
    any interval whose mean speed is not above ``min_speed_rad_s`` (the stuck bit: its
    noisy, slightly negative speed spreads over the first intervals, and its torque is the
    string's reaction, not the friction law)."""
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
    with np.errstate(invalid="ignore", divide="ignore"):
        sel &= sw / np.maximum(counts, 1) > max(0.0, min_speed_rad_s)
    return BinnedCurve(w_rad_s=sw[sel] / counts[sel], tob_nm=st[sel] / counts[sel], counts=counts[sel],
                       edges_rad_s=edges, dropped_first=drop_first)


# --------------------------------------------------------------------------- one law
@dataclass(frozen=True)
class LawFit:
    """One law fitted to the interval means.

    ``coeffs`` the fitted coefficients (names of ``LAW_COEFFS[law]``), ``bitrock`` the
    params, ``residuals_nm`` model - data on the intervals [N m], ``rms_rel`` the RMS
    residual over the mean |TOB| of the intervals, ``aic``/``bic`` the information
    criteria, ``on_bound`` (name, 'lower'|'upper', value) for each coefficient that ended
    on its box, ``problems`` why the fit is not to be trusted (empty when it is).
    """

    law: str
    bitrock: BitRockParams
    coeffs: dict[str, float]
    bounds: tuple[tuple[float, float], ...]
    residuals_nm: FloatArray
    residual_rms_nm: float
    residual_max_nm: float
    rms_rel: float
    aic: float
    bic: float
    nfev: int
    on_bound: tuple[tuple[str, str, float], ...]
    problems: tuple[str, ...]
    findings: tuple[str, ...] = ()

    @property
    def honest(self) -> bool:
        return not self.problems


def _params(law: str, names: Sequence[str], x: Sequence[float], base: BitRockParams) -> BitRockParams:
    return replace(base, law=law, **{n: float(v) for n, v in zip(names, x)})


def _likely_cause(law: str, name: str, side: str) -> str:
    if name == _LEVEL[law] and side == "upper":
        return ("likely cause: unit (the torque is too large for WOB x R: check --tob-unit, --wob-unit and "
                "--bit-radius-m)")
    if name == _LEVEL[law] and side == "lower":
        return ("likely cause: unit or sign (the torque is tiny or negative for WOB x R: check --tob-unit, "
                "--wob-unit, --bit-radius-m and the TOB sign)")
    return (f"likely cause: law (the log's torque/speed shape does not suit '{law}'; try --law auto), or a unit "
            "(check --bit-speed-unit)")


def fit_law(bins: BinnedCurve, wob_n: float, r_bit_m: float, law: str = "eq5", *,
            base: BitRockParams | None = None, bounds: Sequence[tuple[float, float]] | None = None,
            max_rms: float = MAX_RMS, seed: int = 0, maxiter: int = 40, min_bins: int = 8,
            n_starts: int = 32) -> LawFit:
    """Fit ``law``'s coefficients to the interval means: differential evolution over the
    search box (seeded, deterministic), then bounded least squares from its optimum and
    from ``n_starts`` Sobol points of the box; the lowest residual is kept."""
    if law not in LAWS:
        raise CalibrationError(f"unknown bit-rock law {law!r}: choose one of {', '.join(LAWS)} (or auto)")
    names = LAW_COEFFS[law]
    box = tuple(tuple(map(float, b)) for b in (bounds or LAW_BOUNDS[law]))
    if bins.w_rad_s.size < min_bins:
        raise CalibrationError(f"only {bins.w_rad_s.size} non-empty bit-speed intervals after dropping the first "
                               f"(need at least {min_bins}) to fit {', '.join(names)}")
    base = base or BitRockParams()
    w, y = bins.w_rad_s, bins.tob_nm
    scale = float(np.mean(np.abs(y))) or 1.0
    nfev = 0

    def resid(x: FloatArray) -> FloatArray:
        nonlocal nfev
        nfev += 1
        try:
            p = _params(law, names, x, base)
        except Exception:  # a coefficient the dataclass refuses (e.g. v_s = 0): worst case
            return np.full(y.size, 1e6)
        return (np.asarray(bit_torque(w, wob_n, r_bit_m, p)) - y) / scale

    def cost(x: FloatArray) -> float:
        r = resid(x)
        return float(r @ r)

    lo = np.array([b[0] for b in box])
    hi = np.array([b[1] for b in box])
    de = differential_evolution(cost, list(zip(lo, hi)), seed=seed, maxiter=maxiter, popsize=20, tol=1e-10,
                                atol=0.0, polish=False, init="sobol", updating="deferred")
    # then local least squares from the DE optimum and from a Sobol spread over the box (multi-start):
    # DE alone can settle in a wide shallow basin when a coefficient is weakly identified
    from scipy.stats import qmc

    starts = [np.clip(de.x, lo, hi)] + list(lo + (hi - lo) * qmc.Sobol(len(names), seed=seed).random(n_starts))
    best_x, best_c = np.asarray(de.x, float), float(de.fun)
    for x0 in starts:
        sol = least_squares(resid, np.clip(x0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo)), bounds=(lo, hi),
                            method="trf", x_scale="jac", ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=400)
        if 2 * sol.cost < best_c:
            best_x, best_c = sol.x, 2 * float(sol.cost)
    x = best_x
    p = _params(law, names, x, base)
    res = np.asarray(bit_torque(w, wob_n, r_bit_m, p)) - y
    n, k = y.size, len(names)
    rss = float(res @ res)
    ll = n * math.log(max(rss / n, 1e-300))
    rms = math.sqrt(rss / n)
    on_bound = []
    problems: list[str] = []
    findings: list[str] = []
    for name, v, (a, b) in zip(names, x, box):
        tol = 1e-4 * (b - a)
        side = "lower" if v <= a + tol else "upper" if v >= b - tol else None
        if side is None:
            continue
        on_bound.append((name, side, float(v)))
        if side == "lower" and a == 0.0 and name in ZERO_OK:
            findings.append(f"{law}: {name} = 0 (its lower bound): the log shows no such term")
            continue
        problems.append(f"{law}: {name} = {v:.4g} ended on the {side} bound of its search box [{a:g}, {b:g}]; "
                        + _likely_cause(law, name, side))
    rms_rel = rms / scale
    if rms_rel > max_rms:
        problems.append(f"{law}: relative RMS residual {100 * rms_rel:.1f} % is above --max-rms "
                        f"{100 * max_rms:g} %; likely cause: law (the log's torque/speed shape does not suit "
                        f"'{law}'; try --law auto), or a unit or sign slip")
    return LawFit(law=law, bitrock=p, coeffs={nm: float(v) for nm, v in zip(names, x)}, bounds=box,  # type: ignore[arg-type]
                  residuals_nm=res, residual_rms_nm=rms, residual_max_nm=float(np.max(np.abs(res))),
                  rms_rel=rms_rel, aic=ll + 2 * k, bic=ll + k * math.log(n), nfev=nfev + int(sol.nfev),
                  on_bound=tuple(on_bound), problems=tuple(problems), findings=tuple(findings))


def select_law(fits: Sequence[LawFit], criterion: str = "bic") -> LawFit:
    """The honest fit with the lowest ``criterion`` (``aic`` or ``bic``); when none is
    honest, the lowest of all (its ``problems`` say why it is not to be trusted)."""
    if criterion not in ("aic", "bic"):
        raise CalibrationError(f"criterion must be aic or bic, got {criterion!r}")
    pool = [f for f in fits if f.honest] or list(fits)
    return min(pool, key=lambda f: getattr(f, criterion))


def scale_level(p: BitRockParams, m: float) -> BitRockParams:
    """``p`` with its torque scaled by ``m`` (the level coefficients, :data:`LEVEL_COEFFS`, times m)."""
    return replace(p, **{k: getattr(p, k) * m for k in LEVEL_COEFFS[p.law]})


# --------------------------------------------------------------------------- deterministic
@dataclass(frozen=True)
class DeterministicFit:
    """The chosen law's fit on the stick-slip log, plus every candidate's (``candidates``)."""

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
    law: str = "eq5"
    rms_rel: float = 0.0
    candidates: tuple[LawFit, ...] = ()
    selection: str = "given"
    chosen: LawFit | None = None

    def curve(self, w: FloatArray) -> FloatArray:
        """Fitted Tb(w) [N m] at this log's WOB."""
        return np.asarray(bit_torque(np.asarray(w, float), self.wob_n, self.r_bit_m, self.bitrock))

    @property
    def problems(self) -> tuple[str, ...]:
        return self.chosen.problems if self.chosen else ()


def fit_bitrock(bins: BinnedCurve, wob_n: float, r_bit_m: float, *, law: str = "eq5", max_nfev: int = 2000,
                min_bins: int = 8, max_rms: float = MAX_RMS, seed: int = 0, criterion: str = "bic",
                base: BitRockParams | None = None) -> DeterministicFit:
    """Fit ``law`` (or every law for ``law='auto'``, keeping the best by ``criterion``).

    ``max_nfev`` bounds the global search's generations (``max_nfev // 50``, at least 20)."""
    laws = tuple(LAWS) if law == "auto" else (law,)
    maxiter = max(20, max_nfev // 50)
    fits = tuple(fit_law(bins, wob_n, r_bit_m, lw, base=base, max_rms=max_rms, seed=seed, maxiter=maxiter,
                         min_bins=min_bins) for lw in laws)
    best = select_law(fits, criterion) if law == "auto" else fits[0]
    return DeterministicFit(
        bitrock=best.bitrock, bins=bins, wob_n=float(wob_n), r_bit_m=float(r_bit_m), residuals_nm=best.residuals_nm,
        residual_rms_nm=best.residual_rms_nm, residual_max_nm=best.residual_max_nm, nfev=sum(f.nfev for f in fits),
        starts=1, status=1, message="differential evolution + least squares", law=best.law, rms_rel=best.rms_rel,
        candidates=fits, selection=f"auto ({criterion.upper()})" if law == "auto" else "given", chosen=best)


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
