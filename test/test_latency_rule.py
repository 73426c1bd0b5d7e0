"""The latency rule, the spin-up bound and the hand-over trigger, as behaviour (no DDS, no timing).

The plant's supervisor is driven the way plant_node drives it, with a controller that answers
late on purpose; the offline step's delay line is the reference.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drill_twin.config import ControllerConfig, load_twin_config
from drill_twin.core.controllers import check_sampled_stability, delay_stability_limit
from drill_twin.core.plant import SteppedTwin
from drill_twin.core.simulate import make_controller, simulate
from drill_twin.errors import BlowUpError, ConfigError
from drill_twin.runtime.supervisor import DEFAULT_MAX_TORQUE_CMD_NM, Supervisor, SupervisorSettings


def _sup(overrides=None, **settings):
    cfg = load_twin_config(overrides=overrides or {})
    logs: list[tuple[str, str]] = []
    s = Supervisor(cfg, cfg.controller.control_period_s, SupervisorSettings(**settings),
                   log=lambda lvl, text: logs.append((lvl, text)))
    return s, logs


@pytest.mark.parametrize("d", [0, 1, 3])
def test_known_delay_limits(d):
    # roots of z^(d+1) - z^d + g on the unit circle at the limit, inside just below it
    g = delay_stability_limit(d)
    for scale, inside in ((0.99, True), (1.01, False)):
        roots = np.roots([1.0, -1.0] + [0.0] * (d - 1) + [scale * g]) if d else np.roots([1.0, -(1.0 - scale * g)])
        assert (np.abs(roots).max() < 1.0) == inside
    assert delay_stability_limit(0) == pytest.approx(2.0) and delay_stability_limit(1) == pytest.approx(1.0)


def test_stability_check_accounts_for_the_delay_and_says_what_to_change():
    cfg = load_twin_config()  # 100 Hz stiff: KP dt / Ir = 1.33
    assert check_sampled_stability(cfg.controller, 900.0) is None
    w = check_sampled_stability(cfg.controller, 900.0, delay_periods=1)
    assert "UNSTABLE" in w and "1.33 >= 1" in w and "raise control_rate_hz above 133 Hz" in w
    fast = load_twin_config(overrides={"control_rate_hz": 200.0, "command_delay_periods": 1})
    assert check_sampled_stability(fast.controller, 900.0) is None


def test_the_offline_delay_is_what_the_limit_says():
    """One period of delay: 100 Hz stiff blows up (1.33 > 1), 200 Hz does not (0.67 < 1)."""
    with pytest.raises(BlowUpError):
        simulate(load_twin_config(overrides={"command_delay_periods": 1}), 5.0)
    res = simulate(load_twin_config(overrides={"command_delay_periods": 1, "control_rate_hz": 200.0}), 5.0)
    assert np.abs(res.torque_top).max() <= 1.6e6  # never beyond the spin-up command KP Omega = 1.51 MN m


def test_a_delay_needs_a_sampled_controller():
    with pytest.raises(ConfigError, match="needs a sampled controller"):
        ControllerConfig(delay_periods=1)  # continuous (control_period_s = 0)
    assert load_twin_config(overrides={"command_delay_periods": 1}, continuous=True).controller.delay_periods == 0


@pytest.mark.parametrize("d", [1, 2])
def test_lockstep_delay_line_is_the_offline_step_bit_for_bit(d):
    """Lock-step through the supervisor with a delay of d periods = simulate with the same delay."""
    over = {"command_delay_periods": d, "control_rate_hz": 500.0, "wob_kn": 245.0}
    sup, _ = _sup(over)
    ctrl = make_controller(sup.cfg)
    n = 1000  # 2 s
    top, torque = [sup.twin.top_speed], []
    for _ in range(n):
        sup.begin_sample()
        sup.offer(ctrl.update(sup.twin.top_speed, sup.period_s, applied_torque=sup.twin.torque_nm), "A")
        u = sup.lockstep_command(answered=True)
        torque.append(u)
        assert sup.step(u)
        top.append(sup.twin.top_speed)
    ref = simulate(sup.cfg, n * sup.period_s, start="spinup")
    np.testing.assert_array_equal(np.asarray(top), ref.w_top)
    np.testing.assert_array_equal(np.asarray(torque), ref.torque_top[1:])


def _rt_step(sup, reply, *, due=1, silent_s=0.0):
    """One real-time tick: ``reply`` (None: none came in time) answered the sample of this state, then
    ``due`` periods are stepped (a late tick catches up), publishing a sample after each."""
    if reply is not None:
        sup.offer(reply, "A")
    applied = []
    for i in range(due):
        u = sup.realtime_command(silent_s, 0.2, first=i == 0)
        applied.append(u)
        assert sup.step(u), sup.fault
        sup.begin_sample()
    return applied


def test_spin_up_catch_up_never_holds_a_stale_command():
    """The -1.06e7 N m command: a late first tick stepped 5 periods holding the 1.51 MN m spin-up command
    (KP dt / Ir = 1.33: each held period overshoots by a third). Under the rule those periods are bridged."""
    cfg = load_twin_config()
    # the cause, shown with the core alone: the spin-up command held over 5 periods, then the PI answers
    twin, ctrl = SteppedTwin(cfg, cfg.controller.control_period_s), make_controller(cfg)
    u = ctrl.update(twin.top_speed, twin.period_s)
    for _ in range(5):
        twin.step(u)
    worst = 0.0
    for _ in range(5):
        u = ctrl.update(twin.top_speed, twin.period_s)
        worst = max(worst, abs(u))
        twin.step(u)
    # what the old zero-order hold produced: 8.4 MN m, over 5x the spin-up command (the next late tick in
    # that ring reached the -1.06e7 N m the issue saw)
    assert worst > 5.0 * cfg.controller.kp * cfg.omega_set
    # the rule: the same late first tick, then a controller that answers in time
    sup, _ = _sup()
    ctrl = make_controller(sup.cfg)
    sup.begin_sample()
    applied = _rt_step(sup, ctrl.update(sup.twin.top_speed, sup.period_s), due=5)
    # samples 1..4 went out in that one tick: their replies come in the next window, after their periods
    for u in (1e5, 2e5, 3e5, 4e5):
        sup.offer(u, "A")
    for _ in range(500):
        applied += _rt_step(sup, ctrl.update(sup.twin.top_speed, sup.period_s))
    assert sup.bridged_periods == 4 and sup.rejected_commands == 0
    assert max(abs(a) for a in applied) <= 1.01 * sup.cfg.controller.kp * sup.cfg.omega_set
    assert abs(sup.twin.top_speed - sup.cfg.omega_set) < 0.05 * sup.cfg.omega_set


def test_a_controller_that_is_often_late_is_handed_over_and_back():
    """Every other reply late: the plant hands over to its internal loop (WARN), runs bounded, and hands
    back once a whole window is answered in time."""
    sup, logs = _sup()
    ctrl = make_controller(sup.cfg)
    sup.begin_sample()
    late = None
    applied = []
    for k in range(300):  # 3 s, the reply to every odd sample comes after its tick
        u = ctrl.update(sup.twin.top_speed, sup.period_s)
        if late is not None:
            sup.offer(late, "A")  # the previous sample's reply, after its period was integrated
            late = None
        if k % 2:
            applied += _rt_step(sup, None)
            late = u  # it arrives during the next period
        else:
            applied += _rt_step(sup, u)
    sup.offer(late, "A")  # the last late reply
    assert sup.handovers == 1 and sup.degraded is not None
    assert any(lvl == "warning" and "hand-over to the internal speed loop" in t for lvl, t in logs)
    assert sup.report()["degraded"] and sup.report()["degraded_s"] > 1.0
    assert max(abs(a) for a in applied) < DEFAULT_MAX_TORQUE_CMD_NM and sup.fault is None
    for _ in range(150):  # the controller answers in time again: hand-back after one window (1 s)
        applied += _rt_step(sup, ctrl.update(sup.twin.top_speed, sup.period_s))
    assert sup.degraded is None and not sup.fallback_active
    assert any("hand-back" in t for _, t in logs)
    assert abs(sup.twin.top_speed - sup.cfg.omega_set) < 0.1 * sup.cfg.omega_set


def test_realtime_delay_rule_applies_the_answer_d_periods_later():
    sup, _ = _sup({"command_delay_periods": 2, "control_rate_hz": 500.0})
    sup.begin_sample()
    out = []
    for k in range(6):
        out += _rt_step(sup, 1000.0 * (k + 1))
    # the line starts full of the first answer; then sample k's answer applies over period k + 2
    assert out == [1000.0, 1000.0, 1000.0, 2000.0, 3000.0, 4000.0]
    assert sup.bridged_periods == 0 and math.isclose(sup.report()["command_delay_periods"], 2)


def test_simulate_and_severity_map_offer_the_delay_and_warn_for_an_unstable_choice(tmp_path, capsys):
    from drill_twin.cli import main as cli_main

    # 100 Hz, one period late: the warning says why and what to change, then the blow-up is one error line
    assert cli_main(["simulate", "--duration", "5", "--control-rate-hz", "100", "--command-delay-periods", "1"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("warning: ") and "UNSTABLE" in err[0] and "above 133 Hz" in err[0]
    assert err[1].startswith("error: numerical blow-up") and len(err) == 2
    # 200 Hz is stable one period late; the JSON says which delay ran
    assert cli_main(["simulate", "--duration", "5", "--control-rate-hz", "200", "--command-delay-periods", "1",
                     "--json"]) == 0
    out = capsys.readouterr()
    assert '"command_delay_periods": 1' in out.out and "warning" not in out.err
    assert cli_main(["severity-map", "--rpm", "120:120:1", "--wob-kn", "191:191:1", "--duration", "4", "--window",
                     "2", "--command-delay-periods", "1", "--out", str(tmp_path / "m")]) == 2
    assert "needs a sampled controller" in capsys.readouterr().err
    assert cli_main(["severity-map", "--rpm", "120:120:1", "--wob-kn", "191:191:1", "--duration", "4", "--window",
                     "2", "--control-rate-hz", "200", "--command-delay-periods", "1", "--workers", "1",
                     "--no-progress", "--out", str(tmp_path / "m")]) == 0
    assert '"command_delay_periods": 1' in (tmp_path / "m" / "settings.json").read_text()


def test_a_controller_with_its_own_one_period_delay_is_handed_over_before_it_grows_far():
    """On time, but every reply is the command of the sample before (a delay inside the controller): at
    100 Hz the stiff loop is unstable; the growing top-speed error hands over to the internal loop."""
    sup, logs = _sup({"wob_kn": 191.0})
    ctrl = make_controller(sup.cfg)
    sup.begin_sample()
    prev = None
    applied = []
    for _ in range(1500):  # 15 s
        u = ctrl.update(sup.twin.top_speed, sup.period_s)
        applied += _rt_step(sup, u if prev is None else prev)
        prev = u
        if sup.handovers:
            break
    assert sup.handovers == 1 and "top-speed error more than doubled" in sup.degraded and sup.fault is None
    assert sup.rejected_commands == 0  # caught before any command went beyond max_torque_cmd_nm
    assert any("hand-over to the internal speed loop" in t for _, t in logs)
    assert max(abs(a) for a in applied) < DEFAULT_MAX_TORQUE_CMD_NM
    for _ in range(100):  # one window on the internal loop: bounded, no fault
        u = ctrl.update(sup.twin.top_speed, sup.period_s)
        applied += _rt_step(sup, prev)
        prev = u
    # (the external PI, unaware, may now send implausible commands: rejected, never applied)
    assert max(abs(a) for a in applied) < DEFAULT_MAX_TORQUE_CMD_NM and sup.fault is None
