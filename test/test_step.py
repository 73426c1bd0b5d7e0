"""The one compiled step against the plain-numpy oracle (test/oracle.py), and its guarantees.

Tolerances (docs/testing.md): the step adds the six nonzeros of each row of the system matrix
and uses a vectorised tanh within 3 ulp of libm's; the oracle multiplies densely with BLAS and
calls libm. They differ by rounding only. Largest relative difference of severity, final state
and bit speed over every case here after 12 s (12,000 steps): 1.05e-12 on an AMD EPYC (AVX2),
up to 1e-10 measured earlier on an AVX-512 machine; RTOL = 1e-8 keeps a margin of 100x over the
larger, and a wrong coefficient or law moves them by 1e-6 or more. With the same normal draws
the stochastic runs agree to the same tolerance (measured 2.8e-13 here).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from drill_twin.config import TABLE3, TABLE4, BitRockParams, load_twin_config
from drill_twin.core.batch import deterministic_run, realization_rng, run_batch, window_start_index
from drill_twin.core.bitrock import bit_torque, tanh_array
from drill_twin.core.plant import SteppedTwin, make_dynamics
from drill_twin.core.severity import severity
from drill_twin.core.simulate import make_controller, simulate
from drill_twin.core.state import StateLayout
from drill_twin.errors import BlowUpError
from oracle import law_torque, oracle_simulate

RTOL = 1e-8
STRIBECK = BitRockParams(law="stribeck", mu_s=0.5, mu_c=0.25, v_s_rad_s=5.0, viscous_s_rad=0.002)
LINEAR = BitRockParams(law="linear", mu_s=0.5, gamma_s_rad=0.02, mu_min=0.2)


def _cfg(strategy: str, rpm: float = 120.0, wob: float = 245.0, rate_hz: float | None = None, limit: float = 0.0,
         bitrock: BitRockParams | None = None):
    over = {"strategy": strategy, "set_speed_rpm": rpm, "wob_kn": wob, "torque_limit_nm": limit}
    if rate_hz is not None:
        over["control_rate_hz"] = rate_hz
    cfg = load_twin_config(overrides=over, continuous=rate_hz is None)
    return cfg if bitrock is None else replace(cfg, bitrock=bitrock)


def _state_close(a: np.ndarray, b: np.ndarray, rtol: float = RTOL) -> None:
    scale = np.maximum(np.abs(b), 1.0)
    assert np.max(np.abs(a - b) / scale) < rtol


def _sev(t, w, omega, window):
    return severity(t, w, omega, window)


@pytest.mark.parametrize(
    "strategy,rate_hz,limit,wob,law",
    [
        ("stiff", None, 0.0, 245.0, None),  # stick-slip limit cycle
        ("stiff", None, 0.0, 191.0, None),  # smooth
        ("softspeed", None, 0.0, 245.0, None),
        ("ztorque", None, 0.0, 245.0, None),  # the lp state and the top-torque estimate
        ("stiff", None, 30e3, 245.0, None),  # torque limit with anti-windup
        ("stiff", 100.0, 0.0, 245.0, None),  # sampled controller (held torque)
        ("ztorque", 100.0, 0.0, 245.0, None),  # sampled ZTorque: torque estimate from the previous sample
        ("stiff", 100.0, 0.0, 245.0, STRIBECK),  # static-friction laws
        ("stiff", None, 0.0, 245.0, LINEAR),
    ],
)
def test_step_matches_the_plain_oracle(strategy, rate_hz, limit, wob, law):
    cfg = _cfg(strategy, wob=wob, rate_hz=rate_hz, limit=limit, bitrock=law)
    t, wb, xf = oracle_simulate(cfg, 12.0)
    fast = simulate(cfg, 12.0, window_s=5.0)
    np.testing.assert_array_equal(fast.t, t)
    assert fast.severity == pytest.approx(_sev(t, wb, cfg.omega_set, 5.0), rel=RTOL, abs=1e-12)
    _state_close(fast.x_final, xf)
    _state_close(fast.w_bit, wb)
    batch = deterministic_run(cfg, 12.0, window_s=5.0)
    assert batch.severity[0] == fast.severity  # the same step, the same driver: identical


@pytest.mark.parametrize("table,strategy,law", [(TABLE3, "stiff", None), (TABLE4, "softspeed", None),
                                                (TABLE3, "ztorque", None), (TABLE4, "stiff", STRIBECK)])
def test_stochastic_matches_the_oracle_with_same_draws(table, strategy, law):
    cfg = _cfg(strategy, bitrock=law)
    x0 = deterministic_run(cfg, 10.0).x_final[:, 0]
    scfg = replace(cfg, stochastic=table)
    rngs = [realization_rng(7, 3, r) for r in range(3)]
    fast = run_batch(scfg, 6.0, x0, rngs, window_s=3.0, time_chunk_s=1.5)  # normals drawn in 1.5 s pieces
    for r in range(3):
        t, wb, xf = oracle_simulate(scfg, 6.0, x0=x0, seed=[7, 3, r])
        assert fast.severity[r] == pytest.approx(_sev(t, wb, cfg.omega_set, 3.0), rel=RTOL)
        _state_close(fast.x_final[:, r], xf)
    assert len(set(np.round(fast.severity, 12))) == 3  # distinct streams, distinct answers


@pytest.mark.parametrize("law", [BitRockParams(), STRIBECK, LINEAR])
def test_bit_torque_is_the_oracles_law(law):
    w = np.concatenate([np.linspace(-20, 20, 2001), [0.0, 1e-9, -1e-9]])
    got = bit_torque(w, 245e3, 0.108, law)
    ref = np.array([law_torque(law, v, 245e3, 0.108) for v in w])
    assert np.allclose(got, ref, rtol=1e-13, atol=1e-9)
    if law.law != "eq5":  # static friction: the largest torque near rest, falling with speed
        i = int(np.argmax(got))
        assert got[i] == pytest.approx(245e3 * 0.108 * law.mu_s, rel=0.1) and abs(w[i]) < 0.5
        assert got[-4] < 0.8 * got[i]  # at 20 rad/s


def test_ros_path_equals_the_offline_sampled_run_bit_for_bit():
    """SteppedTwin.step + PIController.update (what plant_node and controller_node run) == simulate()."""
    cfg = replace(_cfg("ztorque", rate_hz=100.0), stochastic=TABLE3, seed=5)
    ref = simulate(cfg, 5.0, start="spinup")
    twin = SteppedTwin(cfg, cfg.controller.control_period_s)
    ctrl = make_controller(cfg)
    w = [twin.bit_speed]
    for _ in range(500):
        twin.step(ctrl.update(twin.top_speed, twin.period_s))
        w.append(twin.bit_speed)
    np.testing.assert_array_equal(np.array(w), ref.w_bit)


def test_realizations_are_independent_of_batch_composition():
    """Realization r gives the same answer alone or inside a bigger batch (across cache blocks too)."""
    cfg = replace(_cfg("stiff"), stochastic=TABLE3)
    x0 = deterministic_run(cfg, 5.0).x_final[:, 0]
    many = run_batch(cfg, 3.0, x0, [realization_rng(1, 0, r) for r in range(40)], window_s=2.0)
    one = run_batch(cfg, 3.0, x0, [realization_rng(1, 0, 35)], window_s=2.0)
    assert one.severity[0] == many.severity[35]


def test_blowup_is_flagged_per_realization():
    cfg = replace(_cfg("stiff"), stochastic=TABLE3)
    lay = StateLayout(make_dynamics(cfg).n)
    x0 = np.repeat(deterministic_run(cfg, 5.0).x_final, 4, axis=1)
    x0[lay.bit_w, 1] = np.nan  # realization 1 starts non-finite
    x0[lay.top_w, 3] = 1e4  # realization 3 spins beyond 100x the set speed
    res = run_batch(cfg, 2.0, x0, [realization_rng(0, 0, r) for r in range(4)], window_s=1.0, burn_in=False)
    assert list(res.blown_up) == [1, 3]
    assert res.blowup_index[1] == 1  # found at the first chunk end
    assert np.isnan(res.severity[[1, 3]]).all() and np.isfinite(res.severity[[0, 2]]).all()


def test_unstable_control_is_a_blow_up_not_a_huge_severity():
    cfg = _cfg("stiff", rate_hz=50.0)  # KP dt / Ir = 2.67: the sampled loop is unstable
    with pytest.raises(BlowUpError, match="blow-up at t = 0"):
        simulate(cfg, 30.0)
    assert np.isnan(deterministic_run(cfg, 30.0).severity[0])


def test_twin_plant_reports_a_blow_up_and_keeps_its_state():
    cfg = _cfg("stiff", rate_hz=100.0)
    twin = SteppedTwin(cfg, 0.01)
    twin.step(0.0)
    before = twin.x.copy()
    with pytest.raises(BlowUpError, match="blow-up"):
        twin.step(1e12)  # a wild command: the top drive would pass 100x the set speed in one period
    np.testing.assert_array_equal(twin.x, before)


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
    y = np.concatenate([np.linspace(-40.0, 40.0, 100_001), np.geomspace(1e-300, 1.0, 2000),
                        -np.geomspace(1e-300, 1.0, 2000), [0.0, -0.0, 19.99, 20.0, 20.01]])
    got = tanh_array(y)
    ref = np.tanh(y)
    assert np.all(np.abs(got - ref) <= 3 * np.spacing(np.abs(ref)) + 1e-300)
    assert np.all(got[np.abs(y) >= 20.0] == np.sign(y[np.abs(y) >= 20.0]))


@pytest.mark.parametrize("law", [STRIBECK, LINEAR, BitRockParams(law="stribeck"), BitRockParams(law="linear")])
def test_static_friction_laws_stick_slip_from_rest(law):
    """Velocity weakening from a static peak makes the stiff drive stick and slip at 245 kN (severity > 0.8),
    and the bit really sticks (speed ~0) in the window."""
    r = simulate(_cfg("stiff", bitrock=law), 60.0, window_s=30.0)
    assert r.severity > 0.8
    assert np.abs(r.w_bit[r.t > 30.0]).min() < 0.05


def test_step_stability_check_names_the_fix():
    from drill_twin.core.integrator import check_step_stability

    assert check_step_stability(_cfg("stiff")) is None  # Eq. 5 at 245 kN: dt k_b / I_bit ~ 0.27
    assert check_step_stability(_cfg("stiff", bitrock=STRIBECK)) is None  # eps = 0.05 rad/s: 1.4
    too_sharp = replace(STRIBECK, sign_eps_rad_s=0.01)
    msg = check_step_stability(_cfg("stiff", bitrock=too_sharp))
    assert "UNSTABLE" in msg and "sign_eps_rad_s" in msg


def test_block_order_round_trips_and_pads_with_the_last_realization():
    """The plug-in loop keeps the state in the step's block order (core.step.to_blocks)."""
    from drill_twin.core.simd import LANES
    from drill_twin.core.step import from_blocks, to_blocks

    a = np.arange(3 * 11, dtype=float).reshape(3, 11)
    b = to_blocks(a)
    assert b.shape == (2, 3 * LANES) and b.flags.c_contiguous
    np.testing.assert_array_equal(b[0, LANES:2 * LANES], a[1, :LANES])  # block 0, row 1
    np.testing.assert_array_equal(b[1, :LANES], np.r_[a[0, LANES:], [a[0, -1]] * (2 * LANES - 11)])
    np.testing.assert_array_equal(from_blocks(b, 3, 11), a)


def test_the_step_reads_its_rows_from_the_state_layout():
    """The compiled step takes the state's rows from StateLayout (as plain ints) and refuses a state of
    another string."""
    from drill_twin.core import step

    lay = StateLayout(7)
    rows = lay.rows
    assert (rows.n, rows.size, rows.top_w, rows.bit_w, rows.h, rows.z, rows.lp) == (
        lay.n, lay.size, lay.top_w, lay.bit_w, lay.h, lay.z, lay.lp)
    assert all(type(v) is int for v in rows)
    cfg = _cfg("stiff", rate_hz=100.0)
    cm = step.compile_twin(cfg, cfg.controller.control_period_s)
    assert cm.kernel.rows == cm.layout.rows and cm.kernel.n_sub == cm.n_sub
    x = np.zeros((cm.layout.size + 2, 3))  # two rows too many: another string's state
    with pytest.raises(ValueError, match="layout"):
        step.advance(cm, x, cfg.wob_n, 1)
    with pytest.raises(ValueError, match="layout"):
        step.drift(cm, x[:, 0], cfg.wob_n, torque=0.0)


def test_strided_normals_give_the_same_bits():
    """advance() copies a strided normals array to the layout its overload was compiled for (no
    second compile of the step) and gives the same bits as the contiguous array."""
    from drill_twin.core import step

    cfg = replace(_cfg("stiff", rate_hz=100.0), stochastic=TABLE3)
    cm = step.compile_twin(cfg, cfg.controller.control_period_s)
    x0 = deterministic_run(replace(cfg, stochastic=None), 2.0).x_final[:, 0]
    R, m = 11, 3
    z = np.random.default_rng(7).standard_normal((R, 2 * m * cm.n_sub))

    def go(normals):
        x = np.tile(x0[:, None], (1, R))
        blow = np.full(R, -1, dtype=np.int64)
        rec = np.zeros((m + 1, len(step.REC_COLUMNS), R))
        step.advance(cm, x, cfg.wob_n, m, mode=step.SAMPLED, cc=step.controller_coeffs(cfg),
                     ctrl=np.zeros((step.ctrl_rows(cfg), R)), normals=normals, w_bound=1e4, blow=blow, rec=rec)
        return x, rec, blow

    plain = go(np.ascontiguousarray(z[:, ::2]))
    assert np.isfinite(plain[0]).all() and plain[1][-1].any()
    for other in (go(z[:, ::2]), go(np.ascontiguousarray(z[:, ::2]))):  # strided, then contiguous again
        for a, b in zip(plain, other):
            assert a.tobytes() == b.tobytes()


def test_the_resolved_overload_cache_keys_on_every_given_type():
    """The small-call shortcut (step._call) reuses an overload by numba's type key of the values
    given: values of another type or layout must resolve, and run, their own overload."""
    import numba

    from drill_twin.core import step

    @numba.njit
    def probe(a, out):
        for i in range(out.size):
            out[i] = a[i] * 2 + (0.5 if a.flags.c_contiguous else 0.25)

    base = np.arange(8.0)
    outs = []
    for a in (base, base[::2].copy(), base[::2], base.astype(np.float32)):
        out = np.zeros(4)
        step._call(probe, (a, out), (a, out))
        outs.append(out)
    assert outs[0].tolist() == [0.5, 2.5, 4.5, 6.5]
    assert outs[1].tolist() == [0.5, 4.5, 8.5, 12.5]
    assert outs[2].tolist() == [0.25, 4.25, 8.25, 12.25]  # strided: not the contiguous overload
    assert outs[3].tolist() == outs[0].tolist() and len(probe.overloads) == 3  # float32: its own overload
    again = np.zeros(4)
    step._call(probe, (base[::2], again), (base[::2], again))  # from the cache now
    assert again.tolist() == outs[2].tolist()
