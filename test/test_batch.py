"""The numba batch kernel is the plain Heun step, compiled: checked against simulate().

Tolerances: the kernel adds the six nonzeros of each row of the same matrix ``Plant._A``
that the plain path multiplies densely with BLAS, so the two differ by rounding only.
Severity (max-min of the bit speed) and the final state agree to 1e-9 relative after
tens of thousands of steps (measured ~1e-12..1e-10); with the same normal draws the
stochastic runs agree to the same tolerance.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from drill_twin.config import TABLE3, TABLE4, load_twin_config
from drill_twin.core.batch import deterministic_run, realization_rng, run_batch, window_start_index
from drill_twin.core.plant import make_plant
from drill_twin.core.severity import severity
from drill_twin.core.simulate import simulate

RTOL = 1e-9


def _cfg(strategy: str, rpm: float = 120.0, wob: float = 245.0, rate_hz: float | None = None, limit: float = 0.0):
    over = {"strategy": strategy, "set_speed_rpm": rpm, "wob_kn": wob, "torque_limit_nm": limit}
    if rate_hz is not None:
        over["control_rate_hz"] = rate_hz
    return load_twin_config(overrides=over, continuous=rate_hz is None)


def _state_close(a: np.ndarray, b: np.ndarray, rtol: float = RTOL) -> None:
    scale = np.maximum(np.abs(b), 1.0)
    assert np.max(np.abs(a - b) / scale) < rtol


@pytest.mark.parametrize(
    "strategy,rate_hz,limit,wob",
    [
        ("stiff", None, 0.0, 245.0),  # stick-slip limit cycle
        ("stiff", None, 0.0, 191.0),  # smooth
        ("softspeed", None, 0.0, 245.0),
        ("ztorque", None, 0.0, 245.0),  # the lp state and the top-torque estimate
        ("stiff", None, 30e3, 245.0),  # torque limit with anti-windup
        ("stiff", 100.0, 0.0, 245.0),  # sampled controller (held torque)
        ("ztorque", 100.0, 0.0, 245.0),  # sampled ZTorque: torque estimate from the previous sample
    ],
)
def test_deterministic_matches_plain(strategy, rate_hz, limit, wob):
    cfg = _cfg(strategy, wob=wob, rate_hz=rate_hz, limit=limit)
    plain = simulate(cfg, 25.0, window_s=10.0)
    fast = deterministic_run(cfg, 25.0, window_s=10.0)
    assert fast.blowup_index[0] == -1
    assert fast.severity[0] == pytest.approx(plain.severity, rel=RTOL, abs=1e-12)
    _state_close(fast.x_final[:, 0], plain.x_final)


def test_deterministic_stick_slip_reference_values():
    """Stiff at 120 rpm from rest: stick-slip at 245 kN, none at 191 kN (model-notes 8.1)."""
    hi = deterministic_run(_cfg("stiff", wob=245.0), 150.0).severity[0]
    lo = deterministic_run(_cfg("stiff", wob=191.0), 150.0).severity[0]
    assert hi > 0.8 > lo


@pytest.mark.parametrize("table,strategy", [(TABLE3, "stiff"), (TABLE4, "softspeed"), (TABLE3, "ztorque")])
def test_stochastic_matches_plain_with_same_draws(table, strategy):
    cfg = _cfg(strategy)
    x0 = deterministic_run(cfg, 20.0).x_final[:, 0]
    scfg = replace(cfg, stochastic=table)
    rngs = [realization_rng(7, 3, r) for r in range(3)]
    fast = run_batch(scfg, 15.0, x0, rngs, window_s=8.0, time_chunk_s=4.0)  # normals drawn in 4 s pieces
    for r in range(3):
        plain = simulate(scfg, 15.0, x0=x0, seed=[7, 3, r], window_s=8.0)
        assert fast.severity[r] == pytest.approx(plain.severity, rel=RTOL)
        _state_close(fast.x_final[:, r], plain.x_final)
    assert len(set(np.round(fast.severity, 12))) == 3  # distinct streams, distinct answers


def test_realizations_are_independent_of_batch_composition():
    """Realization r gives the same answer alone or inside a bigger batch."""
    cfg = replace(_cfg("stiff"), stochastic=TABLE3)
    x0 = deterministic_run(cfg, 10.0).x_final[:, 0]
    many = run_batch(cfg, 6.0, x0, [realization_rng(1, 0, r) for r in range(5)], window_s=3.0)
    one = run_batch(cfg, 6.0, x0, [realization_rng(1, 0, 3)], window_s=3.0)
    assert one.severity[0] == many.severity[3]


def test_blowup_is_flagged_per_realization():
    cfg = replace(_cfg("stiff"), stochastic=TABLE3)
    plant = make_plant(cfg)
    x0 = np.repeat(deterministic_run(cfg, 5.0).x_final, 3, axis=1)
    x0[plant.i_bit_w, 1] = np.nan  # realization 1 starts non-finite
    res = run_batch(cfg, 2.0, x0, [realization_rng(0, 0, r) for r in range(3)], window_s=1.0, burn_in=False)
    assert list(res.blown_up) == [1]
    assert res.blowup_index[1] == 1  # found at the first chunk end
    assert np.isnan(res.severity[1]) and np.isfinite(res.severity[[0, 2]]).all()


def test_window_index_matches_severity_mask():
    t = np.arange(0, 1501) * 0.01
    i0 = window_start_index(1500, 0.01, 6.0)
    w = np.arange(t.size, dtype=float)
    assert severity(t, w, 1.0, 6.0) == pytest.approx((w[-1] - w[i0]) / 2.0)
    assert (t >= t[-1] - 6.0 - 1e-9).argmax() == i0


def test_batch_does_not_store_trajectories():
    """Memory is bounded by the time chunk, not the duration (running extrema only)."""
    import tracemalloc

    cfg = replace(_cfg("stiff"), stochastic=TABLE3)
    x0 = deterministic_run(cfg, 5.0).x_final[:, 0]
    run_batch(cfg, 2.0, x0, [realization_rng(0, 0, r) for r in range(4)], time_chunk_s=1.0)  # warm
    peaks = []
    for dur in (4.0, 16.0):
        tracemalloc.start()
        run_batch(cfg, dur, x0, [realization_rng(0, 0, r) for r in range(4)], time_chunk_s=1.0)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    assert peaks[1] < 1.5 * peaks[0] + 64_000


def test_vectorised_tanh_within_3_ulp():
    from drill_twin.core.batch import tanh_array

    y = np.concatenate([np.linspace(-40.0, 40.0, 100_001), np.geomspace(1e-300, 1.0, 2000),
                        -np.geomspace(1e-300, 1.0, 2000), [0.0, -0.0, 19.99, 20.0, 20.01]])
    got = tanh_array(y)
    ref = np.tanh(y)
    assert np.all(np.abs(got - ref) <= 3 * np.spacing(np.abs(ref)) + 1e-300)
    assert np.all(got[np.abs(y) >= 20.0] == np.sign(y[np.abs(y) >= 20.0]))
