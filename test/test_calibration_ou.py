"""The coupled-process fit, rate-robust or honest (issue: CP fit on real logs).

* On a true Ornstein-Uhlenbeck log the exact-discretisation estimate does not depend on
  the logging rate: a 1 kHz log and its 2x, 4x, 20x decimations agree within their stated
  uncertainty.
* The stated uncertainties are not over-confident: their coverage over many seeded
  synthetic logs is what a Gaussian 1 / 2 sigma gives (within the binomial scatter).
* A fluctuation that is not OU-like (coloured, oscillating at 3 Hz, as real rigs show; or
  an OU process seen through a low-pass-filtered sensor) is flagged, with the spread of
  the estimates over decimations, and the OU check passes a true OU log.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import butter, lfilter

from drill_twin.config import TABLE3, BitRockParams, StochasticParams
from drill_twin.core.bitrock import bit_torque
from drill_twin.calibration import fit_stochastic, prepare_log

OMEGA = 4.0 * math.pi
R_BIT = 0.108
WOB = 191e3
TABLE2 = BitRockParams()


def ou_paths(n: int, dt: float, sp: StochasticParams, m: int, rng: np.random.Generator) -> np.ndarray:
    """m exact OU paths of H (stationary start), shape (m, n), kappa1 = nu1 Omega^2."""
    k1 = sp.nu1 * OMEGA**2
    b = math.exp(-k1 * dt)
    var = sp.variance
    xi = rng.standard_normal((m, n)) * math.sqrt(var * (1 - b * b))
    xi[:, 0] = rng.standard_normal(m) * math.sqrt(var)
    return lfilter([1.0], [1.0, -b], xi, axis=1)


def log_from_H(H: np.ndarray, dt: float, sp: StochasticParams = TABLE3, name: str = "steady"):
    """A steady log whose torque ratio is exactly (h + H)^2 at constant bit speed Omega."""
    n = H.size
    t = np.arange(n) * dt
    w = np.full(n, OMEGA)
    tob = np.asarray(bit_torque(w, WOB, R_BIT, TABLE2)) * (sp.h + H) ** 2
    return prepare_log(name, t, w, t, tob, wob_n=WOB, min_samples=100)


def test_true_ou_estimate_does_not_depend_on_the_logging_rate() -> None:
    dt = 1e-3  # 1 kHz, 60 s
    H = ou_paths(60_000, dt, TABLE3, 1, np.random.default_rng(11))[0]
    log = log_from_H(H, dt)
    fits = {k: fit_stochastic(log, TABLE2, R_BIT, OMEGA, decimate=k, check=False) for k in (1, 2, 4, 20)}
    base = fits[1]
    for k, f in fits.items():
        assert f.ou.dt_s == pytest.approx(k * dt)
        # within 3 of the decimated estimate's own sigma (the coarser one is the less certain)
        assert abs(f.params.nu1 - base.params.nu1) < 3 * f.nu1_std, (k, f.params.nu1, base.params.nu1, f.nu1_std)
        assert abs(f.params.nu2 - base.params.nu2) < 3 * f.nu2_std, (k, f.params.nu2, base.params.nu2, f.nu2_std)
        # and each within 4 sigma of the truth
        assert abs(f.params.nu1 - TABLE3.nu1) < 4 * f.nu1_std
        assert abs(f.params.nu2 - TABLE3.nu2) < 4 * f.nu2_std
    chk = fit_stochastic(log, TABLE2, R_BIT, OMEGA).ou_check
    assert chk is not None and chk.ou_like and chk.factors == (1, 2, 4) and not chk.warning


@pytest.mark.parametrize("rate_hz, n", [(50.0, 3000), (1000.0, 20_000)], ids=["50Hz-60s", "1kHz-20s"])
def test_stated_uncertainty_covers_the_truth(rate_hz: float, n: int) -> None:
    """Coverage over 200 seeded logs: |error| < 1 sigma in ~68.3 %, < 2 sigma in ~95.4 %.
    With 200 logs the binomial 3-sigma scatter is +-0.10 and +-0.045."""
    dt = 1.0 / rate_hz
    m = 200
    paths = ou_paths(n, dt, TABLE3, m, np.random.default_rng(int(rate_hz)))
    z1, z2 = [], []
    for H in paths:
        f = fit_stochastic(log_from_H(H, dt), TABLE2, R_BIT, OMEGA, check=False)
        z1.append((f.params.nu1 - TABLE3.nu1) / f.nu1_std)
        z2.append((f.params.nu2 - TABLE3.nu2) / f.nu2_std)
    for z in (np.abs(z1), np.abs(z2)):
        assert abs(np.mean(z < 1) - 0.683) < 0.10, np.mean(z < 1)
        assert np.mean(z < 2) > 0.954 - 0.045, np.mean(z < 2)


def coloured(n: int, dt: float, f_hz: float, zeta: float, std: float, rng: np.random.Generator) -> np.ndarray:
    """Resonant 2nd-order filtered white noise (an oscillating autocorrelation), scaled to ``std``."""
    w0 = 2 * math.pi * f_hz
    # bilinear transform of 1 / (s^2 + 2 zeta w0 s + w0^2)
    from scipy.signal import bilinear

    b, a = bilinear([1.0], [1.0, 2 * zeta * w0, w0 * w0], fs=1.0 / dt)
    x = lfilter(b, a, rng.standard_normal(n + 5000))[5000:]
    return x / x.std() * std


@pytest.mark.parametrize("kind", ["coloured-3Hz", "low-pass-sensor"])
def test_non_ou_fluctuation_is_flagged_with_the_spread(kind: str) -> None:
    dt, n = 1e-3, 30_000
    rng = np.random.default_rng(5)
    if kind == "coloured-3Hz":
        H = coloured(n, dt, 3.0, 0.15, math.sqrt(TABLE3.variance), rng)
    else:  # a true OU seen through a 20 Hz sensor filter
        b, a = butter(2, 20.0, fs=1.0 / dt)
        H = lfilter(b, a, ou_paths(n + 2000, dt, TABLE3, 1, rng)[0])[2000:]
    f = fit_stochastic(log_from_H(H, dt), TABLE2, R_BIT, OMEGA)
    chk = f.ou_check
    assert chk is not None and not chk.ou_like
    assert "not Ornstein-Uhlenbeck-like" in chk.warning and "decimation" in chk.warning and "spread" in chk.warning
    assert max(chk.spread) > 0.3  # the estimates move with the rate
    if kind == "coloured-3Hz":
        assert chk.acf_min < -0.2 and "oscillates" in chk.warning


def test_decimate_hz_fits_at_the_chosen_rate() -> None:
    from drill_twin.calibration import calibrate

    dt = 1e-3
    rng = np.random.default_rng(8)
    H = ou_paths(20_000, dt, TABLE3, 1, rng)[0]
    steady = log_from_H(H, dt)
    t = np.arange(20_000) * dt
    w = OMEGA * np.clip(1.0 - 1.3 * np.cos(2 * np.pi * t / 2.0), 0.0, None)
    ss = prepare_log("ss", t, w, t, np.asarray(bit_torque(w, 245e3, R_BIT, TABLE2)), wob_n=245e3)
    res = calibrate(ss, steady, R_BIT, omega_rad_s=OMEGA, decimate_hz=250.0)
    assert res.stochastic is not None and res.stochastic.decimation == 4
    assert res.stochastic.ou.dt_s == pytest.approx(4e-3)
    assert any("every 4-th sample" in n_ for n_ in res.notes)
    assert abs(res.stochastic.params.nu1 - TABLE3.nu1) < 4 * res.stochastic.nu1_std
