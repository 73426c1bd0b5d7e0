"""The supervisor in speed mode (the plant's ``top_drive_mode: speed``), without DDS.

The commands are speed references [rad/s]: node 0 reaches each at the end of its period through
the one compiled step's prescribed mode, which is what the offline replay
(:func:`drill_twin.core.replay.replay_lanes`) runs, bit for bit. Bad references are rejected and
counted, the last good one held; the fallbacks hold the last reference or ramp it to a stop.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drill_twin.config import load_twin_config
from drill_twin.core.plant import SteppedTwin
from drill_twin.core.replay import replay_lanes, replay_top_speed
from drill_twin.core.step import compile_twin, speed_bound
from drill_twin.errors import BlowUpError, ConfigError
from drill_twin.runtime.supervisor import (CONFLICT_TEXT, SPEED_FALLBACK_STOP_S, Supervisor, SupervisorSettings,
                                           conflict_text)

CASE = {"stochastic": True, "seed": 7, "wob_kn": 245.0}


def _sup(overrides=None, **settings):
    cfg = load_twin_config(overrides={**CASE, **(overrides or {})})
    logs: list[tuple[str, str]] = []
    s = Supervisor(cfg, cfg.controller.control_period_s, SupervisorSettings(command="speed", **settings),
                   log=lambda lvl, text: logs.append((lvl, text)))
    return s, logs


def _series(n, omega):
    k = np.arange(1, n + 1)
    return omega * np.minimum(1.0, k / 100.0) + 0.4 * np.sin(2 * np.pi * 0.02 * k)


def _offline(cfg, refs, central_torque=False):
    """replay_lanes from a fresh SteppedTwin's start state and stream along [w_top(0), refs...]."""
    tw = SteppedTwin(cfg, cfg.controller.control_period_s)
    x = tw.x.reshape(-1, 1).copy()
    rec, blow = replay_lanes(compile_twin(cfg, tw.period_s), x, np.concatenate([[tw.top_speed], refs]), cfg.wob_n,
                             streams=np.array([tw.rng.words()], dtype=np.uint64), w_bound=speed_bound(cfg.omega_set),
                             central_torque=central_torque)
    assert blow[0] == -1
    return rec[:, :, 0]


def _lockstep(sup, refs, writer="A"):
    bit, torque = [sup.twin.bit_speed], [sup.twin.torque_nm]
    for r in refs:
        sup.begin_sample()
        sup.offer(float(r), writer)
        assert sup.step(sup.lockstep_command(answered=True))
        bit.append(sup.twin.bit_speed)
        torque.append(sup.twin.torque_nm)
    return np.array(bit), np.array(torque)


def test_speed_mode_through_the_supervisor_is_the_offline_replay_bit_for_bit():
    sup, _ = _sup()
    refs = _series(300, sup.cfg.omega_set)
    bit, torque = _lockstep(sup, refs)
    rec = _offline(sup.cfg, refs)
    assert np.array_equal(bit, rec[:, 0]) and np.array_equal(torque[1:], rec[1:, 2])
    assert sup.twin.top_speed == rec[-1, 1]
    assert sup.twin.top_speed == pytest.approx(refs[-1], rel=1e-12)  # the reference, reached at the period's end
    assert sup.counters() == dict.fromkeys(sup.counters(), 0)
    # the offline replay's own torque takes the central slope (needs the next sample): it differs by Ir (a' - a) / 2
    central = _offline(sup.cfg, refs, central_torque=True)[:, 2]
    acc = np.diff(np.concatenate([[0.0], refs])) / sup.period_s
    ir = sup.cfg.string.ir_kg_m2
    np.testing.assert_allclose(central[1:-1] - torque[1:-1], ir * (acc[1:] - acc[:-1]) / 2, rtol=1e-6, atol=1e-6)


def test_plant_in_speed_mode_reproduces_simulate_top_speed_from_for_the_same_series():
    """`drill-twin simulate --top-speed-from` (replay_top_speed) from rest, deterministic: the same bit speed."""
    cfg = load_twin_config(overrides={"wob_kn": 200.0})
    sup = Supervisor(cfg, cfg.controller.control_period_s, SupervisorSettings(command="speed"))
    refs = _series(200, cfg.omega_set)
    bit, _ = _lockstep(sup, refs)
    t = np.arange(201) * sup.period_s
    res = replay_top_speed(cfg, t, np.concatenate([[0.0], refs]), w_bit0_rad_s=0.0, tob0_nm=0.0)
    assert res.w_bit.shape == bit.shape
    np.testing.assert_allclose(res.w_bit, bit, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "x", None, True])
def test_non_finite_or_non_numeric_reference_rejected_last_good_held(bad):
    sup, logs = _sup()
    sup.begin_sample()
    sup.offer(3.0, "A")
    assert sup.step(sup.lockstep_command(answered=True))
    sup.begin_sample()
    sup.offer(bad, "A")
    assert sup.step(sup.lockstep_command(answered=True))
    assert sup.rejected_commands == 1 and sup.implausible_commands == 0
    assert sup.twin.speed_ref == 3.0 and math.isfinite(sup.twin.bit_speed)
    assert any("speed_ref" in t for _, t in logs)


def test_reference_beyond_the_bound_rejected_and_counted():
    sup, logs = _sup(max_speed_ref_rad_s=20.0)
    for v in (10.0, 25.0, -20.5, 20.0):
        sup.begin_sample()
        sup.offer(v, "A")
        assert sup.step(sup.lockstep_command(answered=True))
    assert sup.rejected_commands == 2 and sup.implausible_commands == 2 and sup.clamped_commands == 0
    assert sup.twin.speed_ref == 20.0
    assert any("max_speed_ref_rad_s" in t for _, t in logs)


@pytest.mark.parametrize("kind", ["internal", "hold"])
def test_lost_reference_holds_the_last_one(kind):
    sup, _ = _sup(fallback=kind)
    _lockstep(sup, [5.0, 6.0])
    sup.begin_sample()
    ref = sup.lockstep_command(answered=False, why="no speed_ref reply")
    assert sup.fallback_active and sup.watchdog_trips == 1 and ref == 6.0
    assert sup.step(ref)
    for _ in range(5):
        assert sup.step(sup.paced_command())
    assert sup.twin.speed_ref == 6.0 and sup.twin.top_speed == pytest.approx(6.0, rel=1e-12)


def test_zero_fallback_ramps_the_reference_to_a_stop():
    sup, _ = _sup(fallback="zero")
    w = sup.cfg.omega_set
    _lockstep(sup, [w])
    sup.begin_sample()
    first = sup.lockstep_command(answered=False)
    step = w / SPEED_FALLBACK_STOP_S * sup.period_s
    assert first == pytest.approx(w - step, rel=1e-12)
    assert sup.step(first)
    n = int(math.ceil(SPEED_FALLBACK_STOP_S / sup.period_s))
    refs = [first]
    for _ in range(n):
        r = sup.paced_command()
        refs.append(r)
        assert sup.step(r)
    assert np.all(np.diff(refs) <= 0) and refs[-1] == 0.0 and min(refs) == 0.0


def test_realtime_bridges_a_late_reference_with_the_last_one():
    sup, _ = _sup()
    sup.begin_sample()
    sup.offer(4.0, "A")
    assert sup.step(sup.realtime_command(0.0, 0.2, first=True))
    sup.begin_sample()  # no reply in time for this period
    ref = sup.realtime_command(0.01, 0.2, first=True)
    assert ref == 4.0 and sup.bridged_periods == 1 and sup.late_commands == 1 and not sup.fallback_active
    assert sup.step(ref)


def test_conflict_names_the_speed_ref_topic():
    sup, _ = _sup()
    sup.begin_sample()
    sup.offer(1.0, "A")
    sup.offer(1.0, "B")
    assert sup.conflict is not None and conflict_text("speed") in sup.conflict
    assert conflict_text("speed") == "more than one publisher on top_drive/speed_ref"
    assert conflict_text() == CONFLICT_TEXT
    rep = sup.report()
    assert rep["top_drive_mode"] == "speed" and rep["command_topic"] == "top_drive/speed_ref"


def test_torque_mode_is_the_default_and_reports_it():
    cfg = load_twin_config(overrides=CASE)
    sup = Supervisor(cfg, cfg.controller.control_period_s)
    assert not sup.speed_mode and sup.report()["top_drive_mode"] == "torque"
    assert sup.report()["command_topic"] == "top_drive/torque_cmd"


def test_a_blow_up_in_speed_mode_is_a_fault_and_the_state_is_kept():
    sup, _ = _sup(max_speed_ref_rad_s=1e4)
    x = sup.twin.x.copy()
    sup.begin_sample()
    sup.offer(5e3, "A")  # 100x the set speed is the core's physical bound
    assert not sup.step(sup.lockstep_command(answered=True))
    assert sup.fault is not None and np.array_equal(sup.twin.x, x) and sup.twin.steps == 0
    tw = SteppedTwin(sup.cfg, sup.period_s)
    with pytest.raises(BlowUpError):
        tw.step_speed(5e3)


@pytest.mark.parametrize("settings", [{"command": "position"}, {"command": "speed", "max_speed_ref_rad_s": 0.0},
                                      {"command": "speed", "max_speed_ref_rad_s": math.inf}])
def test_bad_speed_settings_are_config_errors(settings):
    with pytest.raises(ConfigError):
        SupervisorSettings(**settings)
