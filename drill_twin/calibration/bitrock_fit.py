"""The bit-rock law fit (Eq. 19 and its siblings).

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
"""


from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import differential_evolution, least_squares

from ..config import BitRockParams
from ..errors import CalibrationError
from ..core.bitrock import LAW_BOUNDS, LAW_COEFFS, LAWS, bit_torque

__all__ = [
    "EQ19_BOUNDS",
    "LEVEL_COEFFS",
    "ZERO_OK",
    "MAX_RMS",
    "BinnedCurve",
    "LawFit",
    "DeterministicFit",
    "bin_tob",
    "fit_law",
    "fit_bitrock",
    "select_law",
    "scale_level",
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


