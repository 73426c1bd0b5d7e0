"""The ROS-free supervisor of the twin plant (drill_twin.runtime.supervisor), without DDS.

Each behaviour the plant node relies on is driven here by calling the supervisor the way
the node's loop does: watchdog and fallbacks (bumpless internal loop), resume, command
checks (non-finite, implausible, clamped), the one-controller rule, faults, the severity
bound, parameter changes at a step boundary and the JSON report.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from drill_twin.config import load_twin_config
from drill_twin.core.plant import SteppedTwin
from drill_twin.core.simulate import make_controller, simulate
from drill_twin.errors import ConfigError
from drill_twin.runtime.supervisor import (CONFLICT_TEXT, SEVERITY_BOUND, Supervisor, SupervisorSettings,
                                           write_summary)


def _sup(overrides=None, **settings):
    cfg = load_twin_config(overrides={"wob_kn": 191.0, **(overrides or {})})
    logs: list[tuple[str, str]] = []
    s = Supervisor(cfg, cfg.controller.control_period_s, SupervisorSettings(**settings),
                   log=lambda lvl, text: logs.append((lvl, text)))
    return s, logs


def _closed_loop(sup, n, writer="A"):
    """n closed lock-step steps with drill_twin's PI answering each sample (one writer)."""
    ctrl = make_controller(sup.cfg)
    for _ in range(n):
        sup.begin_sample()
        sup.offer(ctrl.update(sup.twin.top_speed, sup.period_s), writer)
        assert sup.step(sup.lockstep_command(answered=True))
    return ctrl


def test_rclpy_stays_out_of_the_runtime():
    code = "import sys, drill_twin.runtime.supervisor; print('rclpy' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "False", r.stderr


def test_closed_loop_through_the_supervisor_is_the_core_bit_for_bit():
    sup, _ = _sup()
    _closed_loop(sup, 300)
    ref = simulate(sup.cfg, 3.0, start="spinup")
    assert sup.twin.steps == 300
    assert sup.twin.bit_speed == ref.w_bit[-1] and sup.twin.top_speed == ref.w_top[-1]
    w = ref.w_bit
    assert sup.severity() == pytest.approx((w.max() - w.min()) / (2 * ref.omega_set), rel=1e-12)
    assert sup.counters() == dict.fromkeys(sup.counters(), 0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "12", None, True])
def test_non_finite_or_non_numeric_command_rejected_last_good_held(bad):
    sup, logs = _sup()
    _closed_loop(sup, 5)
    good = sup.last_good_cmd
    sup.begin_sample()
    sup.offer(bad, "A")
    assert sup.lockstep_command(answered=True) == good
    assert sup.rejected_commands == 1 and sup.implausible_commands == 0
    assert any(lvl == "warning" and "rejected" in t for lvl, t in logs)


def test_implausible_command_rejected_and_counted_with_no_torque_limit():
    sup, logs = _sup()
    assert math.isinf(sup.cfg.controller.torque_limit_nm)  # no torque limit set
    _closed_loop(sup, 5)
    good = sup.last_good_cmd
    sup.begin_sample()
    sup.offer(1e12, "A")  # one 1e12 N m command
    assert sup.lockstep_command(answered=True) == good
    assert sup.rejected_commands == 1 and sup.implausible_commands == 1 and sup.clamped_commands == 0
    assert any("implausible" in t and "max_torque_cmd_nm" in t for _, t in logs)
    # the bound is a setting: a tighter one rejects a command a looser one accepts
    tight, _ = _sup(max_torque_cmd_nm=1e4)
    assert tight.check_command(2e4) is None and tight.implausible_commands == 1
    assert sup.check_command(2e4) == 2e4


def test_torque_limit_clamps_and_counts():
    sup, _ = _sup({"torque_limit_nm": 30e3})
    sup.begin_sample()
    sup.offer(50e3, "A")
    assert sup.step(sup.lockstep_command(True))
    assert sup.twin.torque_nm == 30e3 and sup.clamped_commands == 1
    sup.begin_sample()
    sup.offer(-80e3, "A")
    sup.step(sup.lockstep_command(True))
    assert sup.twin.torque_nm == -30e3 and sup.clamped_commands == 2 and sup.rejected_commands == 0


def test_internal_fallback_takes_over_bumplessly_and_holds_the_set_speed():
    sup, logs = _sup(fallback="internal")
    _closed_loop(sup, 1000)  # 10 s: spun up
    applied = sup.twin.torque_nm
    sup.begin_sample()
    u0 = sup.lockstep_command(answered=False, why="test silence")
    assert sup.fallback_active and sup.watchdog_trips == 1
    assert any("watchdog: test silence" in t for _, t in logs)
    # bumpless: the first internal torque carries on from the last applied one (a cold PI, z = 0,
    # would start at KP e only)
    cold = sup.cfg.controller.kp * (sup.cfg.omega_set - sup.twin.top_speed)
    assert abs(u0 - applied) < 0.02 * abs(applied) and abs(cold - applied) > 0.5 * abs(applied)
    sup.step(u0)
    for _ in range(1500):  # 15 s on the internal loop alone (no replies)
        sup.begin_sample()
        sup.step(sup.paced_command())
    assert sup.fallback_active
    assert abs(sup.twin.top_speed - sup.cfg.omega_set) < 0.05 * sup.cfg.omega_set


@pytest.mark.parametrize("kind", ["hold", "zero"])
def test_hold_and_zero_fallbacks(kind):
    sup, _ = _sup(fallback=kind)
    _closed_loop(sup, 200)
    applied = sup.twin.torque_nm
    u = sup.lockstep_command(answered=False)
    assert u == (applied if kind == "hold" else 0.0)


def test_resume_after_three_samples_in_a_row_from_one_writer():
    sup, _ = _sup()
    _closed_loop(sup, 10)
    sup.begin_sample()
    sup.step(sup.lockstep_command(answered=False))
    ctrl = make_controller(sup.cfg)
    seq = [["B"], [], ["B"], ["B"], ["B"]]  # a gap restarts the count
    for k, writers in enumerate(seq):
        sup.begin_sample()
        for w in writers:
            sup.offer(ctrl.update(sup.twin.top_speed, sup.period_s), w)
        sup.step(sup.paced_command())
        assert sup.fallback_active == (k < len(seq) - 1), k
    assert sup.conflict is None and sup.watchdog_trips == 1  # a restarted controller is no conflict


def test_two_writers_answering_one_sample_is_a_conflict():
    sup, logs = _sup()
    _closed_loop(sup, 10)
    sup.begin_sample()
    sup.offer(1000.0, "A")
    sup.offer(-5000.0, "B")
    assert sup.conflict is not None and CONFLICT_TEXT in sup.conflict and sup.conflicts == 1
    assert CONFLICT_TEXT == "more than one publisher on top_drive/torque_cmd"
    assert any(lvl == "error" and CONFLICT_TEXT in t for lvl, t in logs)
    assert sup.clear_conflict() and sup.conflict is None
    assert not sup.clear_conflict()


def test_a_reply_from_another_writer_in_the_closed_loop_is_a_conflict():
    """The second controller's stale reply to sample k, arriving first after sample k+1: caught before stepping."""
    sup, _ = _sup()
    _closed_loop(sup, 10, writer="A")
    sup.begin_sample()
    sup.offer(123.0, "B")
    assert sup.conflict is not None and sup.conflicts == 1


def test_realtime_conflict_falls_back_and_resumes_when_cleared():
    sup, _ = _sup(fallback="hold")
    sup.begin_sample()
    sup.offer(100.0, "A")
    assert sup.realtime_command(0.0, 0.2, True) == 100.0
    sup.step(100.0)
    sup.begin_sample()
    sup.offer(100.0, "A")
    sup.offer(-1e5, "B")
    u = sup.realtime_command(0.0, 0.2, True)
    assert sup.fallback_active and sup.watchdog_trips == 1 and u == sup.twin.torque_nm == 100.0
    sup.clear_conflict()
    sup.begin_sample()
    sup.offer(200.0, "A")
    assert sup.realtime_command(0.0, 0.2, True) == 200.0 and not sup.fallback_active


def test_realtime_watchdog_trips_after_the_timeout_only():
    sup, _ = _sup(fallback="hold")
    sup.begin_sample()
    sup.offer(500.0, "A")
    assert sup.step(sup.realtime_command(0.0, 0.2, True))
    sup.begin_sample()
    # a late period is bridged by the fallback (here: hold the applied torque), not a watchdog trip
    assert sup.realtime_command(0.1, 0.2, True) == 500.0 and sup.late_commands == 1 and sup.bridged_periods == 1
    assert not sup.fallback_active
    sup.step(500.0)
    sup.begin_sample()
    assert sup.realtime_command(0.25, 0.2, True) == 500.0 and sup.fallback_active and sup.watchdog_trips == 1


def test_a_controller_gone_silent_is_a_watchdog_trip_even_after_a_lateness_hand_over():
    """No reply for the watchdog's time means the controller is gone: the watchdog trips, whether the
    periods before were answered (the lateness hand-over has not fired) or late (it had fired)."""
    for late_first in (False, True):
        sup, _ = _sup(fallback="hold")
        silent = 0.0
        for k in range(400):  # answered every period, then (late_first) every other one, then silent
            sup.begin_sample()
            answered = k < 100 or (late_first and k < 300 and k % 2 == 0)
            if answered:
                sup.offer(500.0, "A")
                silent = 0.0
            else:
                silent += sup.period_s
            sup.step(sup.realtime_command(silent, 0.2, True))
            if late_first and k == 299:
                assert sup.handovers == 1 and sup.degraded is not None and sup.watchdog_trips == 0
        assert sup.watchdog_trips == 1 and sup.fallback_active and sup.degraded is None, late_first


class _RealtimeLoop:
    """The plant node's real-time loop on a fake wall clock: each tick steps one period with the
    supervisor's silence, then publishes the next sample (its wall time to the supervisor); the
    controller (drill_twin's PI) answers a sample ``answer_s`` after it went out, or not at all."""

    def __init__(self, sup, timeout_s=0.2, answer_s=0.001):
        self.sup, self.timeout_s, self.answer_s = sup, timeout_s, answer_s
        self.ctrl = make_controller(sup.cfg)
        self.t = 100.0  # [s] the fake wall clock
        self.pending: list[tuple[float, float]] = []  # replies on their way: (arrival, torque)
        self.publish()

    def publish(self, answered=True):
        self.sup.begin_sample(self.t)
        if answered:
            self.pending.append((self.t + self.answer_s, self.ctrl.update(self.sup.twin.top_speed, self.sup.period_s)))

    def receive(self):
        """Take every reply that has arrived by now (the node drains them before each tick)."""
        while self.pending and self.pending[0][0] <= self.t:
            wall, u = self.pending.pop(0)
            self.sup.offer(u, "A", wall)

    def tick(self, answered=True, stall_s=0.0):
        """Wait one period (plus a stall of the plant's own), take the replies, step, publish."""
        self.t += self.sup.period_s + stall_s
        self.receive()
        if stall_s:  # the pacer: sim time slipped by the stall (its periods given up)
            self.sup.excuse(round(stall_s / self.sup.period_s) * self.sup.period_s)
        assert self.sup.step(self.sup.realtime_command(self.sup.silence(self.t), self.timeout_s, True))
        self.publish(answered)


def test_a_stall_of_the_plant_itself_with_every_sample_answered_is_no_silence():
    """1 s of the plant stopped (descheduled, a GC pause, SIGSTOP; 5x the watchdog's timeout), every
    sample it published answered: no trip. The time since the last reply (1 s) would have tripped."""
    sup, logs = _sup(fallback="hold")
    loop = _RealtimeLoop(sup)
    for _ in range(50):
        loop.tick()
    loop.t += 0.002
    loop.receive()
    assert sup.silence(loop.t) == 0.0  # every published sample answered
    loop.t += 1.0  # the plant stops (its last sample's reply already taken) ...
    assert sup.silence(loop.t) == 0.0  # ... and nothing it published waits for an answer
    loop.tick()
    for _ in range(50):
        loop.tick()
    assert sup.watchdog_trips == 0 and not sup.fallback_active and sup.bridged_periods == 0
    assert not any("watchdog" in t for _, t in logs)


def test_a_stall_of_the_plant_before_it_publishes_is_no_silence():
    """The plant stops for 1 s after taking a reply, before publishing the next sample: when it wakes,
    its new sample is unanswered for no time at all (a bridged period, no trip)."""
    sup, _ = _sup(fallback="hold")
    loop = _RealtimeLoop(sup)
    for _ in range(50):
        loop.tick()
    loop.t += 0.002
    loop.receive()  # the last reply taken
    assert sup.step(sup.realtime_command(sup.silence(loop.t), 0.2, True))
    loop.t += 1.0  # stopped inside its tick: the sample of state k goes out 1 s late
    loop.publish()
    # the next tick at once: its reply (1 ms away) is not there yet
    assert 0.0 <= sup.silence(loop.t) < 1e-9
    assert sup.step(sup.realtime_command(sup.silence(loop.t), 0.2, True))
    assert sup.watchdog_trips == 0 and sup.bridged_periods == 1
    loop.publish()
    for _ in range(50):
        loop.tick()
    assert sup.watchdog_trips == 0 and not sup.fallback_active


def test_a_stall_of_the_plant_with_a_reply_on_its_way_is_excused():
    """The plant stops for 1 s just after publishing a sample; the reply reaches it after it woke (its
    own middleware was stopped too). The slipped periods are the plant's own: no silence of the
    controller's; without the excuse the sample would look unanswered for 1 s."""
    sup, _ = _sup(fallback="hold")
    loop = _RealtimeLoop(sup)
    for _ in range(50):
        loop.tick()
    loop.answer_s = 1.005 + loop.sup.period_s
    loop.tick()  # publishes the sample whose reply is on its way through the stall
    loop.answer_s = 0.001
    assert sup.silence(loop.t + 1.0) > 0.9  # unexcused, 1 s of silence
    loop.tick(stall_s=1.0)  # the reply is not there yet: a bridged period, no trip
    assert sup.watchdog_trips == 0 and sup.bridged_periods == 1
    for _ in range(50):
        loop.tick()
    assert sup.watchdog_trips == 0 and not sup.fallback_active


def test_a_controller_silent_after_a_sample_trips_the_watchdog_as_before():
    """Samples go out on time, no reply comes: the watchdog trips once the oldest unanswered sample
    is older than the timeout, with its message; the first reply after it answers every sample."""
    sup, logs = _sup(fallback="hold")
    loop = _RealtimeLoop(sup)
    for _ in range(50):
        loop.tick()
    trip_at = None
    loop.publish(answered=False)  # the controller is gone from here on
    loop.pending.clear()
    for k in range(40):
        loop.tick(answered=False)
        if sup.watchdog_trips and trip_at is None:
            trip_at = k
    # the unanswered sample went out one period before the first silent tick: 0.2 s later, the trip
    assert sup.watchdog_trips == 1 and sup.fallback_active and trip_at in (19, 20, 21), trip_at
    assert any(lvl == "warning" and "watchdog: no torque_cmd for 0.2" in t for lvl, t in logs)
    assert sup.silence(loop.t) > 0.3  # still silent: the record keeps the oldest
    sup.begin_sample(loop.t)  # a sample sent again keeps its first time
    assert sup.silence(loop.t) > 0.3
    sup.offer(1000.0, "A", loop.t)  # a restarted controller answers the latest sample: all answered
    assert sup.silence(loop.t + 5.0) == 0.0
    assert sup.realtime_command(0.0, 0.2, True) == 1000.0 and not sup.fallback_active


def test_blow_up_is_a_fault():
    """50 Hz sampling is unstable for the stiff gains (KP dt / Ir = 2.67 > 2): the run must fault."""
    sup, logs = _sup({"control_rate_hz": 50.0, "wob_kn": 245.0})
    ctrl = make_controller(sup.cfg)
    ok = True
    for _ in range(3000):  # 60 s
        sup.begin_sample()
        sup.offer(ctrl.update(sup.twin.top_speed, sup.period_s), "A")
        u = sup.lockstep_command(True)
        if not math.isfinite(u):
            u = sup.last_good_cmd
        ok = sup.step(u)
        if not ok:
            break
    sup.finish()
    assert sup.fault is not None and sup.report()["fault"] == sup.fault
    assert any(lvl == "error" and "FAULT" in t for lvl, t in logs)


def test_speeds_beyond_the_physical_bound_are_a_fault_never_a_result():
    """A top torque no drive has (applied directly, past the command check) drives speeds far past the set speed."""
    sup, _ = _sup()
    for _ in range(50):
        if not sup.step(1e9):
            break
    sup.finish()
    assert sup.fault is not None  # the core's blow-up check or the severity bound, never a number
    s = sup.severity()
    assert sup.report()["complete"] and (math.isnan(s) or s > SEVERITY_BOUND or "step" in sup.fault)
    assert sup.exit_code == 1


def test_the_exit_status_is_0_for_a_run_that_ended_and_1_after_a_fault():
    sup, _ = _sup()
    _closed_loop(sup, 20)
    assert sup.exit_code == 0  # (ended on request: not finished)
    sup.finish()
    assert sup.fault is None and sup.exit_code == 0
    sup.set_fault("another sim-time source publishes /clock")
    assert sup.exit_code == 1


def test_parameter_change_takes_effect_at_the_next_step_boundary():
    sup, logs = _sup()
    ctrl = _closed_loop(sup, 100)
    cfg245 = load_twin_config(overrides={"wob_kn": 245.0})
    sup.queue_params(cfg245, ["wob_kn"])
    assert sup.twin.wob_n == 191e3  # queued, not applied mid-step
    assert sup.apply_pending() == ["wob_kn"] and sup.twin.wob_n == 245e3
    assert sup.apply_pending() == []
    assert any("WOB -> 245 kN from step 100" in t for _, t in logs)
    for _ in range(100):
        sup.begin_sample()
        sup.offer(ctrl.update(sup.twin.top_speed, sup.period_s), "A")
        sup.step(sup.lockstep_command(True))
    # the offline twin with the change before step 100 gives the same state, bit for bit
    tw = SteppedTwin(load_twin_config(overrides={"wob_kn": 191.0}), sup.period_s)
    c2 = make_controller(tw.cfg)
    for k in range(200):
        u = c2.update(tw.top_speed, tw.period_s)
        if k == 100:
            tw.wob_n = 245e3
        tw.step(u)
    np.testing.assert_array_equal(tw.x, sup.twin.x)


def test_report_and_summary_round_trip(tmp_path):
    sup, _ = _sup()
    _closed_loop(sup, 50)
    sup.begin_sample()
    sup.offer(math.nan, "A")
    sup.finish()
    rep = sup.report({"mode": "lockstep", "wall_s": 1.5})
    f = tmp_path / "s.json"
    write_summary(f, rep)
    back = json.loads(f.read_text())
    assert back["steps"] == 50 and back["rejected_commands"] == 1 and back["complete"] is True
    assert back["mode"] == "lockstep" and back["fault"] is None and back["conflict"] is None
    assert back["max_torque_cmd_nm"] == 1e7 and math.isclose(back["severity"], sup.severity())
    assert not (tmp_path / "s.json.tmp").exists()


@pytest.mark.parametrize("settings, key", [({"fallback": "bogus"}, "fallback"), ({"max_torque_cmd_nm": 0.0}, "max_torque"),
                                           ({"max_torque_cmd_nm": math.inf}, "max_torque"),
                                           ({"severity_window_s": -1.0}, "severity_window_s")])
def test_bad_settings_are_config_errors(settings, key):
    with pytest.raises(ConfigError, match=key):
        SupervisorSettings(**settings)
