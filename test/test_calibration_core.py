"""Calibration math (drill_twin.calibration) on synthetic arrays with known answers.

Each test builds data whose exact parameters are known (the bit-rock curve itself, an
exact Ornstein-Uhlenbeck path) and checks the estimate against a stated tolerance: exact
for noise-free curves, k sigma of the MLE's asymptotic standard deviation for random
paths (whose formula is itself checked against a seeded Monte Carlo).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drill_twin.config import TABLE3, BitRockParams, StochasticParams, twin_config
from drill_twin.core.bitrock import friction_shape
from drill_twin.calibration import (
    EQ19_BOUNDS,
    BinnedCurve,
    LogData,
    bin_tob,
    calibrate,
    fit_bitrock,
    fit_stochastic,
    ou_mle,
    prepare_log,
)
from drill_twin.errors import CalibrationError
from drill_twin.params import PARAMS_BY_NAME

TABLE2 = BitRockParams()
R_BIT = 0.108
OMEGA = 4.0 * math.pi  # 120 rpm


def ou_path(n: int, kappa1: float, kappa2: float, dt: float, rng: np.random.Generator, m: int = 1) -> np.ndarray:
    """Exact OU transitions (stationary start), shape (m, n)."""
    var = kappa2**2 / (2 * kappa1)
    b = math.exp(-kappa1 * dt)
    s = math.sqrt(var * (1 - b * b))
    xi = rng.standard_normal((m, n))
    H = np.empty((m, n))
    H[:, 0] = math.sqrt(var) * xi[:, 0]
    for i in range(1, n):
        H[:, i] = b * H[:, i - 1] + s * xi[:, i]
    return H


def steady_log(n: int, sp: StochasticParams, rng: np.random.Generator, wob_n: float = 191e3,
               noise_nm: float = 0.0) -> LogData:
    dt = 0.02
    t = np.arange(n) * dt
    w = OMEGA + 0.3 * np.sin(0.7 * t)  # the bit turns at ~Omega (slow wander)
    H = ou_path(n, sp.nu1 * OMEGA**2, sp.nu2 * OMEGA, dt, rng)[0]
    tob = wob_n * R_BIT * sp.a0m * (sp.h + H) ** 2 * friction_shape(w, TABLE2) + noise_nm * rng.standard_normal(n)
    return prepare_log("steady", t, w, t, tob, wob_n=wob_n)


# --------------------------------------------------------------------------- binning
def test_binning_means_and_first_interval_dropped() -> None:
    w = np.array([0.0, 0.05, 0.5, 0.6, 1.0, 1.0])
    tob = np.array([9.0, 11.0, 1.0, 3.0, 5.0, 7.0])
    b = bin_tob(w, tob, n_bins=4, drop_first=1)
    # edges 0, .25, .5, .75, 1: first bin (0, .05) dropped; bin 2 holds .5 and .6; bin 3 is empty... 1.0 goes last
    np.testing.assert_allclose(b.edges_rad_s, [0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(b.w_rad_s, [0.55, 1.0])
    np.testing.assert_allclose(b.tob_nm, [2.0, 6.0])
    np.testing.assert_array_equal(b.counts, [2, 2])
    b0 = bin_tob(w, tob, n_bins=4, drop_first=0)
    np.testing.assert_allclose(b0.tob_nm, [10.0, 2.0, 6.0])


def test_binning_constant_speed_refused() -> None:
    with pytest.raises(CalibrationError, match="constant"):
        bin_tob(np.ones(10), np.ones(10))


# --------------------------------------------------------------------------- Eq. 19
def test_fit_recovers_table2_from_exact_curve() -> None:
    w = np.linspace(0.3, 27.0, 99)
    wob = 245e3
    tob = wob * R_BIT * TABLE2.a0 * friction_shape(w, TABLE2)
    bins = BinnedCurve(w, tob, np.ones(w.size, dtype=np.int64), np.linspace(0, 27, 101), 1)
    fit = fit_bitrock(bins, wob, R_BIT)
    got = np.array([fit.bitrock.a0, fit.bitrock.a1, fit.bitrock.a2, fit.bitrock.a3])
    np.testing.assert_allclose(got, [TABLE2.a0, TABLE2.a1, TABLE2.a2, TABLE2.a3], rtol=1e-6)
    assert fit.residual_rms_nm < 1e-6
    lo, hi = EQ19_BOUNDS
    assert all(lo[i] <= got[i] <= hi[i] for i in range(4))


def test_fit_respects_eq19_bounds() -> None:
    # a curve needing a0 > 10 (huge torque) must end on the bound, not beyond it
    w = np.linspace(0.3, 27.0, 50)
    tob = 245e3 * R_BIT * 30.0 * friction_shape(w, TABLE2)
    fit = fit_bitrock(BinnedCurve(w, tob, np.ones(50, dtype=np.int64), np.linspace(0, 27, 51), 1), 245e3, R_BIT)
    assert fit.bitrock.a0 <= 10.0 and fit.bitrock.a1 <= 5.0 and fit.bitrock.a2 <= 15.0 and fit.bitrock.a3 <= 10.0


def test_fit_is_deterministic_and_global() -> None:
    """The global search is seeded: the same bins give the same coefficients; starting far
    from Table 2 does not matter (no start list to miss the optimum)."""
    w = np.linspace(0.3, 27.0, 50)
    tob = 245e3 * R_BIT * TABLE2.a0 * friction_shape(w, TABLE2) * 0.9
    bins = BinnedCurve(w, tob, np.ones(50, dtype=np.int64), np.linspace(0, 27, 51), 1)
    a, b = fit_bitrock(bins, 245e3, R_BIT, seed=3), fit_bitrock(bins, 245e3, R_BIT, seed=3)
    assert a.bitrock == b.bitrock
    assert a.bitrock.a0 == pytest.approx(0.9 * TABLE2.a0, rel=1e-5) and a.rms_rel < 1e-6


def test_fit_needs_enough_intervals() -> None:
    w = np.array([1.0, 2.0, 3.0])
    with pytest.raises(CalibrationError, match="non-empty bit-speed intervals"):
        fit_bitrock(BinnedCurve(w, w, np.ones(3, dtype=np.int64), np.arange(4.0), 1), 245e3, R_BIT)


# --------------------------------------------------------------------------- OU MLE
def test_ou_mle_std_matches_monte_carlo() -> None:
    """The asymptotic standard deviations the recovery tolerances rest on, checked by a
    seeded Monte Carlo of 300 exact OU paths (their own sampling error is ~4 %)."""
    k1, k2, dt, n = TABLE3.nu1 * OMEGA**2, TABLE3.nu2 * OMEGA, 0.02, 3000
    H = ou_path(n, k1, k2, dt, np.random.default_rng(7), m=300)
    est = [ou_mle(h, dt) for h in H]
    k1s = np.array([e.kappa1 for e in est])
    k2s = np.array([e.kappa2 for e in est])
    pred_k1 = np.mean([e.kappa1_std for e in est])
    pred_k2 = np.mean([e.kappa2_rel_std * e.kappa2 for e in est])
    assert abs(k1s.std() / pred_k1 - 1) < 0.2
    assert abs(k2s.std() / pred_k2 - 1) < 0.2
    # unbiased within 4 sigma of the mean of 300
    assert abs(k1s.mean() - k1) < 4 * pred_k1 / math.sqrt(300) + 0.01 * k1
    assert abs(k2s.mean() - k2) < 4 * pred_k2 / math.sqrt(300) + 0.01 * k2


def test_ou_mle_pairs_mask_and_refusals() -> None:
    rng = np.random.default_rng(3)
    H = ou_path(5000, 50.0, 0.5, 0.02, rng)[0]
    full = ou_mle(H, 0.02)
    masked = ou_mle(H, 0.02, pairs=np.arange(H.size - 1) % 2 == 0)
    assert masked.n_pairs == (H.size - 1 + 1) // 2
    assert abs(masked.kappa1 - full.kappa1) < 4 * masked.kappa1_std
    with pytest.raises(CalibrationError, match="beta1"):
        ou_mle(np.tile([1.0, -1.0], 500) + 0.01 * rng.standard_normal(1000), 0.02)
    with pytest.raises(CalibrationError, match="constant"):
        ou_mle(np.zeros(500), 0.02)
    with pytest.raises(CalibrationError, match="pairs"):
        ou_mle(H[:50], 0.02)


# --------------------------------------------------------------------------- stochastic step
@pytest.mark.parametrize("sp", [TABLE3, StochasticParams(nu1=0.0317, nu2=0.0167, a0m=0.2290)], ids=["table3", "table4"])
def test_stochastic_step_recovers_known_process(sp: StochasticParams) -> None:
    n = 15000  # 5 min at 50 Hz
    log = steady_log(n, sp, np.random.default_rng(11), noise_nm=20.0)
    fit = fit_stochastic(log, TABLE2, R_BIT, OMEGA)
    k = 4.0  # 4 sigma of the asymptotic std, plus 1 % for the slow bit-speed wander around Omega
    assert abs(fit.params.nu1 - sp.nu1) < k * fit.nu1_std + 0.01 * sp.nu1
    assert abs(fit.params.nu2 - sp.nu2) < k * fit.nu2_std + 0.01 * sp.nu2
    # a0m = mean of a0m (h+H)^2: its std is 2 sqrt(var) / sqrt(n_eff); 1 % is > 5 sigma here
    assert fit.params.a0m == pytest.approx(sp.a0m, rel=0.01)
    assert fit.iterations == 2  # Eq. 24-26 estimate the mean, so h only shifts H_exp (see module doc)
    assert abs(fit.ou.beta2) < 1e-3
    assert np.mean(fit.process) == pytest.approx(1.0, abs=0.01)


def test_stochastic_iteration_limit_raises() -> None:
    log = steady_log(3000, TABLE3, np.random.default_rng(1))
    with pytest.raises(CalibrationError, match="did not converge in 1 iteration"):
        fit_stochastic(log, TABLE2, R_BIT, OMEGA, max_iterations=1)


def test_stochastic_opposite_sign_torque_raises() -> None:
    log = steady_log(3000, TABLE3, np.random.default_rng(5))
    tob = log.tob_nm.copy()
    tob[::100] *= -1.0
    bad = LogData("steady", log.t_s, log.bit_speed_rad_s, tob, log.wob_n)
    with pytest.raises(CalibrationError, match="30 samples have TOB of the opposite sign"):
        fit_stochastic(bad, TABLE2, R_BIT, OMEGA)


# --------------------------------------------------------------------------- log checks
def _series(n: int = 1000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) * 0.02
    return t, np.full(n, OMEGA), np.full(n, 5000.0)


def test_prepare_log_too_few_samples() -> None:
    t, w, tob = _series(100)
    with pytest.raises(CalibrationError, match="too few bit speed samples: 100"):
        prepare_log("x", t, w, t, tob, wob_n=1e5)


def test_prepare_log_time_backwards() -> None:
    t, w, tob = _series()
    tb = t.copy()
    tb[500] = tb[498]
    with pytest.raises(CalibrationError, match="time goes backwards in TOB at sample 500"):
        prepare_log("x", t, w, tb, tob, wob_n=1e5)


def test_prepare_log_receive_time_jitter_pairs_by_index() -> None:
    """Receive stamps quantised to a 30 ms clock (what a recorder under sim time logs):
    repeats and jitter, so samples are paired by index at the mean (or given) rate."""
    t, w, tob = _series()
    w = w + np.arange(t.size)  # identifiable samples
    jit = np.floor(t / 0.03) * 0.03
    log = prepare_log("x", jit, w, jit, tob, wob_n=1e5)
    assert any("not a sampling clock" in n for n in log.notes)
    np.testing.assert_allclose(np.diff(log.t_s), (jit[-1] - jit[0]) / (t.size - 1))
    np.testing.assert_array_equal(log.bit_speed_rad_s, w)
    exact = prepare_log("x", jit, w, jit, tob, wob_n=1e5, rate_hz=50.0)
    np.testing.assert_allclose(exact.t_s - exact.t_s[0], t)
    assert not exact.notes
    one_lost = prepare_log("x", jit[:-1], w[:-1], jit, tob, wob_n=1e5)  # e.g. the last message, at shutdown
    assert one_lost.n == 999 and any("counts differ (999 vs 1000)" in n for n in one_lost.notes)
    with pytest.raises(CalibrationError, match="cannot pair bit speed and TOB: 990 and 1000"):
        prepare_log("x", jit[:-10], w[:-10], jit, tob, wob_n=1e5)


def test_prepare_log_nan_refuse_counts_and_skip_drops() -> None:
    t, w, tob = _series()
    w[[3, 4]] = np.nan
    tob[7] = np.inf
    with pytest.raises(CalibrationError, match=r"3 NaN/inf samples \(bit speed: 2 of 1000, TOB: 1 of 1000\)"):
        prepare_log("x", t, w, t, tob, wob_n=1e5)
    log = prepare_log("x", t, w, t, tob, wob_n=1e5, nan="skip")
    assert log.n == 997 and log.n_dropped == 3
    assert 3 * 0.02 not in log.t_s and 7 * 0.02 not in log.t_s
    assert np.all(np.isfinite(log.bit_speed_rad_s)) and np.all(np.isfinite(log.tob_nm))


def test_prepare_log_aligns_other_stamps_and_averages_wob() -> None:
    t, w, tob = _series()
    tw = t + 0.005  # bit speed stamped 5 ms later, linear in time
    lin = 10.0 + tw
    wob_t = t[::5]
    log = prepare_log("x", tw, lin, t, tob, t_wob_s=wob_t, wob_series_n=np.full(wob_t.size, 2e5))
    np.testing.assert_allclose(log.bit_speed_rad_s, 10.0 + log.t_s)
    assert log.wob_n == pytest.approx(2e5)
    assert log.t_s[0] == pytest.approx(0.02)  # the first TOB stamp precedes every bit-speed stamp
    with pytest.raises(CalibrationError, match="no WOB"):
        prepare_log("x", t, w, t, tob)


# --------------------------------------------------------------------------- both steps
def stick_slip_log(n: int, rng: np.random.Generator) -> LogData:
    """A synthetic stick-slip cycle: bit speed sweeps 0..2 Omega, TOB on the Table 2 curve."""
    t = np.arange(n) * 0.02
    w = OMEGA * np.clip(1.0 - 1.3 * np.cos(2 * np.pi * t / 8.0), 0.0, None)
    tob = 245e3 * R_BIT * TABLE2.a0 * friction_shape(w, TABLE2) + 10 * rng.standard_normal(n)
    return prepare_log("stick-slip", t, w + 0.01 * rng.standard_normal(n), t, tob, wob_n=245e3)


def test_calibrate_end_to_end_and_params_file_keys() -> None:
    rng = np.random.default_rng(2)
    res = calibrate(stick_slip_log(9000, rng), steady_log(9000, TABLE3, rng), R_BIT, omega_rad_s=OMEGA)
    assert res.deterministic.bitrock.a0 == pytest.approx(TABLE2.a0, rel=0.02)
    p = res.to_params()
    real = {k for k in p if not k.startswith("calibration.")}
    assert real == {"bitrock_law", "a0", "a1", "a2", "a3", "stochastic", "nu1", "nu2", "a0m"}
    assert real <= set(PARAMS_BY_NAME) and p["bitrock_law"] == "eq5"
    assert not any(k in PARAMS_BY_NAME for k in p if k.startswith("calibration."))
    cfg = twin_config({k: p[k] for k in real})  # the twin accepts it: stochastic, with the calibrated values
    assert cfg.stochastic is not None and cfg.stochastic.nu1 == pytest.approx(p["nu1"])
    assert cfg.wob_kn == PARAMS_BY_NAME["wob_kn"].default  # the data's WOB does not override the user's


def test_calibrate_refuses_swapped_logs() -> None:
    rng = np.random.default_rng(4)
    steady = steady_log(3000, TABLE3, rng)
    ss = stick_slip_log(3000, rng)
    with pytest.raises(CalibrationError, match="no stick-slip in the stick-slip log"):
        calibrate(steady, steady, R_BIT, omega_rad_s=OMEGA)
    with pytest.raises(CalibrationError, match="steady log shows stick-slip"):
        calibrate(ss, ss, R_BIT, omega_rad_s=OMEGA)


# --------------------------------------------------------------------------- fuzz
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402

_values = arrays(np.float64, st.integers(0, 700),
                 elements=st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                                    st.floats(-30.0, 30.0)))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(w=_values, tob=_values, jitter=st.booleans(), nan=st.sampled_from(["refuse", "skip"]))
def test_any_arrays_give_a_result_or_a_calibration_error(w: np.ndarray, tob: np.ndarray, jitter: bool, nan: str) -> None:
    """Whatever the arrays hold (NaN, inf, any length, constant, negative), the calibration
    either succeeds or raises CalibrationError: never another exception."""
    n = min(w.size, tob.size)
    t = np.arange(n) * 0.02
    if jitter:
        t = np.floor(t / 0.03) * 0.03
    with np.errstate(over="ignore"):
        tob = tob[:n] * 1e3
    try:
        log = prepare_log("fuzz", t, w[:n], t, tob, wob_n=2e5, nan=nan, min_samples=100)  # type: ignore[arg-type]
        calibrate(log, log, R_BIT, omega_rad_s=OMEGA)
    except CalibrationError:
        pass


_BASE: dict[str, LogData] = {}


def _base_logs() -> tuple[LogData, LogData]:
    if not _BASE:
        rng = np.random.default_rng(9)
        _BASE["ss"], _BASE["st"] = stick_slip_log(2000, rng), steady_log(2000, TABLE3, rng)
    return _BASE["ss"], _BASE["st"]


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(which=st.sampled_from(["ss", "st"]), field=st.sampled_from(["w", "tob", "t"]),
       idx=st.lists(st.integers(0, 1999), min_size=1, max_size=50),
       value=st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -1e6, 1e12, 1e-300]),
       scale=st.floats(1e-6, 1e6), nan=st.sampled_from(["refuse", "skip"]))
def test_corrupted_good_logs_give_a_result_or_a_calibration_error(which: str, field: str, idx: list[int], value: float,
                                                                  scale: float, nan: str) -> None:
    """Valid logs with corrupted samples (NaN, inf, zeros, spikes, a clock stepping back,
    rescaled torque): a result or a CalibrationError, never another exception."""
    logs = dict(zip(("ss", "st"), _base_logs()))
    log = logs[which]
    arrays_ = {"t": log.t_s.copy(), "w": log.bit_speed_rad_s.copy(), "tob": log.tob_nm.copy() * scale}
    arrays_[field][idx] = value
    try:
        logs[which] = prepare_log(which, arrays_["t"], arrays_["w"], arrays_["t"], arrays_["tob"], wob_n=log.wob_n,
                                  nan=nan)  # type: ignore[arg-type]
        calibrate(logs["ss"], logs["st"], R_BIT, omega_rad_s=OMEGA)
    except CalibrationError:
        pass


# --------------------------------------------------------------------------- other laws
LAW_TRUTH = {
    "eq5": BitRockParams(),
    "stribeck": BitRockParams(law="stribeck", mu_s=0.30, mu_c=0.12, v_s_rad_s=2.0, viscous_s_rad=0.004),
    "linear": BitRockParams(law="linear", mu_s=0.35, gamma_s_rad=0.03, mu_min=0.15),
}


@pytest.mark.parametrize("law", sorted(LAW_TRUTH))
def test_level_coefficients_scale_the_whole_law(law: str) -> None:
    """Eq. 31's level ratio multiplies LEVEL_COEFFS[law]: that must scale bit_torque itself by m."""
    from drill_twin.core.bitrock import bit_torque
    from drill_twin.calibration import scale_level

    p = LAW_TRUTH[law]
    w = np.linspace(-3.0, 30.0, 301)
    np.testing.assert_allclose(bit_torque(w, 700.0, 0.025, scale_level(p, 1.37)),
                               1.37 * np.asarray(bit_torque(w, 700.0, 0.025, p)), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("law", sorted(LAW_TRUTH))
def test_each_law_is_recovered_from_its_exact_curve(law: str) -> None:
    from drill_twin.core.bitrock import LAW_COEFFS, bit_torque
    from drill_twin.calibration import fit_law

    p = LAW_TRUTH[law]
    w = np.linspace(0.3, 12.0 if law != "eq5" else 27.0, 99)
    tob = np.asarray(bit_torque(w, 700.0, 0.025, p))
    bins = BinnedCurve(w, tob, np.ones(w.size, dtype=np.int64), np.linspace(0, w[-1], 101), 1)
    f = fit_law(bins, 700.0, 0.025, law)
    assert f.honest and f.rms_rel < 1e-5, f.problems
    for k in LAW_COEFFS[law]:
        assert f.coeffs[k] == pytest.approx(getattr(p, k), rel=1e-3, abs=1e-6), k


@pytest.mark.slow
@pytest.mark.parametrize("law", sorted(LAW_TRUTH))
def test_auto_selects_the_generating_law(law: str) -> None:
    from drill_twin.core.bitrock import bit_torque

    rng = np.random.default_rng(9)
    p = LAW_TRUTH[law]
    w = np.linspace(0.3, 12.0, 99)
    tob = np.asarray(bit_torque(w, 700.0, 0.025, p))
    tob = tob * (1 + 0.005 * rng.standard_normal(w.size))
    bins = BinnedCurve(w, tob, np.ones(w.size, dtype=np.int64), np.linspace(0, 12, 101), 1)
    fit = fit_bitrock(bins, 700.0, 0.025, law="auto")
    assert fit.law == law, [(c.law, c.bic, c.problems) for c in fit.candidates]
    assert len(fit.candidates) == 3 and fit.selection == "auto (BIC)"


def test_a_coefficient_on_its_bound_is_named_with_the_cause() -> None:
    from drill_twin.core.bitrock import bit_torque
    from drill_twin.calibration import fit_law

    # a Stribeck-shaped curve (peak at rest) with Eq. 5: a1 runs to its bound trying to make a step
    w = np.linspace(0.3, 12.0, 99)
    tob = np.asarray(bit_torque(w, 700.0, 0.025, LAW_TRUTH["stribeck"]))
    bins = BinnedCurve(w, tob, np.ones(w.size, dtype=np.int64), np.linspace(0, 12, 101), 1)
    f = fit_law(bins, 700.0, 0.025, "eq5")
    assert not f.honest and any(n == "a1" and side == "upper" for n, side, _v in f.on_bound)
    assert any("a1 = " in p and "upper bound" in p and "likely cause: law" in p for p in f.problems)
    # 1000x the torque (a kN.m / N.m slip): the level coefficient ends on its upper bound, cause: unit
    g = fit_law(BinnedCurve(w, tob * 1e3, bins.counts, bins.edges_rad_s, 1), 700.0, 0.025, "stribeck")
    assert any("mu_s = " in p and "upper bound" in p and "unit" in p for p in g.problems)
