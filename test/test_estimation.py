"""The live twin offline: the ensemble Kalman filter must earn its keep.

Figures (the same cases): ``.venv/bin/python benchmarks/bench_estimator.py --accuracy``.

The truth is the plant (the sampled stiff loop at 100 Hz that ``plant_node`` + ``controller_node``
run, stochastic Table 3, seed 3, 120 rpm, 245 kN, from rest) with its rock 20 % stronger or weaker
than the estimator's nominal model, or with another law. The estimator joins 20 s in, knowing
only the surface samples (top speed, applied top torque); from 30 s after that it is judged on the
DMM truth: RMS error of the bit-speed estimate, the share of time the truth lies within 2 std,
and the severity over the last 60 s. With an exact model, members driven by the measured torque
track the bit by themselves, so the cases here have the rock off or the law wrong; and the same
members without the update (the open-loop forecast) must fail the same test.
"""

from __future__ import annotations

import functools
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from drill_twin.config import TABLE3, twin_config
from drill_twin.core.estimation import EnsembleEstimator, EstimatorConfig, running_severity
from drill_twin.core.severity import severity
from drill_twin.core.simulate import simulate
from drill_twin.core.step import HELD, advance
from drill_twin.errors import ConfigError

pytestmark = pytest.mark.numerics  # the compiled step over 90 s of 128 members per case

TRUTH_S = 110.0  # the severity window (60 s) after the judged start
JOIN_S = 20.0
JUDGE_FROM_S = JOIN_S + 30.0
PERIOD_S = 0.01  # the control rate of the graph, 100 Hz

RMS_MAX = 1.5  # [rad/s] the bar
COVER_MIN = 0.80
SEVERITY_TOL = 0.15


def model_config():
    """The estimator's model: the nominal twin (Table 3, stiff, 120 rpm, 245 kN)."""
    return replace(twin_config({"stochastic": True, "seed": 3}), stochastic=TABLE3)


@functools.lru_cache(maxsize=None)
def truth(rock: float, law: str = "eq5"):
    """The plant's run: the sampled stiff loop, from rest, seed 3, the rock ``rock`` x the model's."""
    cfg = model_config()
    cfg = replace(cfg, stochastic=replace(TABLE3, a0m=TABLE3.a0m * rock), bitrock=replace(cfg.bitrock, law=law))
    assert cfg.controller.control_period_s == PERIOD_S
    return simulate(cfg, TRUTH_S, start="spinup", seed=3)


def follow(tr, *, open_loop: bool = False, torque=None, speed=None, **settings) -> dict[str, float]:
    """Run the estimator on the truth's surface samples (or the ``torque``/``speed`` sensors' readings of
    them) from JOIN_S on and judge it from JUDGE_FROM_S."""
    torque = tr.torque_top if torque is None else torque
    speed = tr.w_top if speed is None else speed
    cfg = model_config()
    est = EnsembleEstimator(cfg, EstimatorConfig(**settings), PERIOD_S)
    k0 = int(round(JOIN_S / PERIOD_S))
    rows = []
    for k in range(k0 + 1, tr.t.size):  # torque_top[k]: applied over (k-1, k]; w_top[k]: measured at k
        e = est.step(float(torque[k]), None if open_loop else float(speed[k]))
        rows.append((tr.t[k], e.bit_speed_rad_s, e.bit_speed_std_rad_s, e.severity, tr.w_bit[k]))
    a = np.array(rows)
    m = a[:, 0] >= JUDGE_FROM_S - 1e-9
    err = a[m, 1] - a[m, 4]
    true_sev = severity(tr.t, tr.w_bit, cfg.omega_set, 60.0)
    return {
        "rms": float(np.sqrt(np.mean(err ** 2))),
        "cover": float(np.mean(np.abs(err) <= 2.0 * a[m, 2])),
        "severity_error": abs(float(a[-1, 3]) - true_sev),
        "true_severity": true_sev,
        "finite": bool(np.isfinite(a[:, 1:4]).all()),
        "max_estimate": float(np.max(np.abs(a[:, 1]))),
        "rock_factor": est.estimate().rock_factor,
    }


@functools.lru_cache(maxsize=None)
def _judged(rock: float, law: str, open_loop: bool) -> tuple[tuple[str, float], ...]:
    return tuple(follow(truth(rock, law), open_loop=open_loop).items())


def judged(rock: float, law: str = "eq5", *, open_loop: bool = False) -> dict[str, float]:
    """:func:`follow` on the truth's own surface samples, run once per case for the module (the filter is
    deterministic: ``test_same_seed_same_numbers``), so two tests that judge the same case share the run."""
    return dict(_judged(rock, law, open_loop))


def passes(s: dict[str, float]) -> bool:
    """The issue's test: all three bars."""
    return s["rms"] <= RMS_MAX and s["cover"] >= COVER_MIN and s["severity_error"] <= SEVERITY_TOL


@pytest.mark.slow
def test_weaker_rock_the_filter_passes_the_bar():
    """Rock x 0.8: the rig drills smoothly where the nominal model predicts stick-slip."""
    s = judged(0.8)
    assert s["true_severity"] < 0.8  # the case is what it claims: no stick-slip in the rig
    assert s["rms"] <= RMS_MAX, s
    assert s["cover"] >= COVER_MIN, s
    assert s["severity_error"] <= SEVERITY_TOL, s
    assert s["rock_factor"] < 0.9, s  # it found the rock weaker


@pytest.mark.slow
def test_stronger_rock_the_filter_passes_the_bar():
    """Rock x 1.2: severe stick-slip. Measured RMS 1.41-1.49 rad/s over filter seeds 0-3 (seed 0, this
    test: 1.48), 95-96 % within 2 std, severity within 0.011; the open-loop forecast 6.5 rad/s. Most of
    what remains is one stick of the truth's that lasts 1 s longer than the members' (a strong-rock
    excursion of the coupled process just before it sticks, seen at the surface a wave travel time later)."""
    s = judged(1.2)
    o = judged(1.2, open_loop=True)
    assert s["true_severity"] > 0.8
    assert s["rms"] <= RMS_MAX, s
    assert s["cover"] >= COVER_MIN, s
    assert s["severity_error"] <= SEVERITY_TOL, s
    assert s["rms"] <= 0.5 * o["rms"], (s, o)
    # it found the rock stronger, near the truth's 1.2 (a correction of the offset once per period, not
    # per integrator step, found 1.32: the law saw the nominal rock through the slips)
    assert 1.1 < s["rock_factor"] < 1.35, s


@pytest.mark.slow
def test_real_surface_sensors_weaker_rock():
    """The surface as a rig logs it: the torque through a 30 ms first-order sensor lag with 1 % noise,
    the top speed with coloured (AR(1), 0.2 s) noise of 0.05 rad/s. The bar still holds."""
    tr = truth(0.8)
    rng = np.random.default_rng(11)
    n = tr.t.size
    a = math.exp(-PERIOD_S / 0.2)
    e = rng.normal(0.0, 0.05 * math.sqrt(1 - a * a), n)
    noise = np.zeros(n)
    for k in range(1, n):
        noise[k] = a * noise[k - 1] + e[k]
    b = math.exp(-PERIOD_S / 0.03)
    lagged = np.empty(n)
    lagged[0] = tr.torque_top[0]
    for k in range(1, n):
        lagged[k] = b * lagged[k - 1] + (1 - b) * tr.torque_top[k]
    s = follow(tr, torque=lagged * (1 + 0.01 * rng.standard_normal(n)), speed=tr.w_top + noise)
    assert passes(s), s


@pytest.mark.slow
@pytest.mark.parametrize("rock", [0.8, 1.2])
def test_the_open_loop_forecast_fails_the_same_test(rock):
    """The same members driven by the measured torque, no update: the test must reject it."""
    o = judged(rock, open_loop=True)
    assert not passes(o), o
    assert o["rms"] > 3 * RMS_MAX, o


@pytest.mark.slow
def test_a_wrong_law_degrades_without_diverging():
    """Stribeck truth (static friction, the largest torque at rest), Eq. 5 model."""
    s = judged(1.0, "stribeck")
    assert s["true_severity"] > 0.8  # the Stribeck rig sticks and slips
    assert s["finite"], s
    assert s["max_estimate"] < 4 * model_config().omega_set, s
    assert s["rms"] <= 3.0, s  # degraded at worst to twice the bar (measured 1.36 rad/s)
    assert s["severity_error"] <= 0.3, s


def _short_run(seed: int, n: int = 200) -> np.ndarray:
    tr = truth(0.8)
    est = EnsembleEstimator(model_config(), EstimatorConfig(members=16, seed=seed, prior_spinup_s=5.0), PERIOD_S)
    k0 = int(round(JOIN_S / PERIOD_S))
    return np.array([[getattr(est.step(float(tr.torque_top[k]), float(tr.w_top[k])), f) for f in
                      ("bit_speed_rad_s", "bit_speed_std_rad_s", "tob_nm", "rock_factor")]
                     for k in range(k0 + 1, k0 + 1 + n)])


@pytest.mark.slow
def test_same_seed_same_numbers():
    a, b, c = _short_run(5), _short_run(5), _short_run(6)
    np.testing.assert_array_equal(a, b)  # the same compiled step and numpy on the same inputs
    assert not np.array_equal(a, c)


def test_the_estimate_is_the_ensemble_mean_and_std():
    est = EnsembleEstimator(model_config(), EstimatorConfig(members=16, seed=1, prior_spinup_s=5.0), PERIOD_S)
    e = est.step(10e3, 12.5)
    wb = est.x[est.lay.bit_w]
    assert e.bit_speed_rad_s == pytest.approx(float(wb.mean()), rel=1e-12)
    assert e.bit_speed_std_rad_s == pytest.approx(float(wb.std(ddof=1)), rel=1e-12)
    assert e.bit_speed_std_rad_s > 0.0  # the prior's snapshots differ
    assert e.t_s == pytest.approx(PERIOD_S)


def test_running_severity():
    w = np.array([0.0, 25.0, 12.0])
    assert running_severity(w, 12.5) == pytest.approx(1.0)
    assert math.isnan(running_severity(np.empty(0), 12.5))


@pytest.mark.parametrize("field, value, words", [
    ("members", 1, "members"), ("speed_noise_rad_s", 0.0, "speed_noise_rad_s"), ("inflation", 0.5, "inflation"),
    ("torque_noise_nm", 0.0, "torque_noise_nm"), ("torque_noise_nm", float("nan"), "torque_noise_nm"),
    ("rock_bound", float("nan"), "rock_bound"), ("seed", -1, "seed")])
def test_bad_settings_are_named(field, value, words):
    with pytest.raises(ConfigError, match=words):
        EstimatorConfig(**{field: value})


def test_the_forecast_steps_like_the_twin_when_the_rock_is_nominal():
    """The forecast calls the step once per integrator step (the rock offset's correction after each);
    with no offset it is the twin's own period, bit for bit: the noise streams' positions carry on."""
    est = EnsembleEstimator(model_config(), EstimatorConfig(members=8, seed=2, prior_spinup_s=5.0), PERIOD_S)
    est.b[:] = 0.0
    est._walk = 0.0
    x, streams, ctrl = est.x.copy(), est.streams.copy(), est.ctrl.copy()
    ctrl[3] = 12e3
    for _ in range(3):
        est.forecast(12e3)
    advance(est.cm, x, est.cfg.wob_n, 3, mode=HELD, ctrl=ctrl, streams=streams, w_bound=est.w_bound)
    np.testing.assert_array_equal(est.x, x)
    np.testing.assert_array_equal(est.streams, streams)


def test_the_torque_balance_update_can_be_left_out():
    """torque_noise_nm = inf: the top speed alone updates (the first sample has no previous speed: the same)."""
    cfg = model_config()
    a = EnsembleEstimator(cfg, EstimatorConfig(members=8, seed=1, prior_spinup_s=5.0), PERIOD_S)
    b = EnsembleEstimator(cfg, EstimatorConfig(members=8, seed=1, prior_spinup_s=5.0, torque_noise_nm=math.inf),
                          PERIOD_S)
    assert a.step(10e3, 12.5) == b.step(10e3, 12.5)
    ea, eb = a.step(10e3, 12.6), b.step(10e3, 12.6)
    assert math.isfinite(eb.bit_speed_rad_s) and ea != eb


def test_a_deterministic_model_is_refused():
    with pytest.raises(ConfigError, match="stochastic"):
        EnsembleEstimator(replace(model_config(), stochastic=None), EstimatorConfig(members=8), PERIOD_S)


@pytest.mark.slow
def test_the_core_imports_no_rclpy():
    code = "import sys, drill_twin.core.estimation; print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
