"""The plant's /diagnostics policy (drill_twin.runtime.diagnostics), without DDS."""

from __future__ import annotations

import pytest

from drill_twin.config import load_twin_config
from drill_twin.runtime.diagnostics import ERROR, JITTER_WARN_MS, OK, WARN, PlantDiagnostics, plant_level
from drill_twin.runtime.supervisor import Supervisor

HEALTHY = dict(fault=None, conflict=None, degraded=None, fallback_active=False, fallback="internal", realtime=True,
               dmm_jitter_p99_ms=0.5)


def test_a_healthy_plant_is_ok():
    assert plant_level(**HEALTHY) == (OK, "running")


@pytest.mark.parametrize("change, expected", [
    (dict(fault="numerical blow-up at t = 1.240 s"), (ERROR, "fault: numerical blow-up at t = 1.240 s")),
    (dict(conflict="more than one publisher on top_drive/torque_cmd (2 writers answering)"),
     (ERROR, "more than one publisher on top_drive/torque_cmd (2 writers answering)")),
    (dict(degraded="30% late"), (WARN, "handed over to the internal speed loop: 30% late")),
    (dict(fallback_active=True, fallback="hold"), (WARN, "fallback 'hold': controller silent")),
    (dict(dmm_jitter_p99_ms=2.5), (WARN, "DMM stream jitter p99 above 2 ms")),
])
def test_each_condition_has_its_level(change, expected):
    assert plant_level(**{**HEALTHY, **change}) == expected


def test_the_first_match_wins():
    worst = dict(fault="x", conflict="c", degraded="d", fallback_active=True, dmm_jitter_p99_ms=50.0)
    assert plant_level(**{**HEALTHY, **worst}) == (ERROR, "fault: x")
    assert plant_level(**{**HEALTHY, **worst, "fault": None}) == (ERROR, "c")
    assert plant_level(**{**HEALTHY, **worst, "fault": None, "conflict": None})[1].startswith("handed over")
    # a hand-over is on the fallback too: it says why, not just "silent"
    assert plant_level(**{**HEALTHY, "degraded": "d", "fallback_active": True}) == (
        WARN, "handed over to the internal speed loop: d")


def test_jitter_warns_only_in_real_time_and_only_above_the_bound():
    assert plant_level(**{**HEALTHY, "dmm_jitter_p99_ms": JITTER_WARN_MS}) == (OK, "running")
    assert plant_level(**{**HEALTHY, "dmm_jitter_p99_ms": JITTER_WARN_MS + 1e-9})[0] == WARN
    assert plant_level(**{**HEALTHY, "realtime": False, "dmm_jitter_p99_ms": 50.0}) == (OK, "running")


def test_a_status_is_due_every_diagnostics_period_of_sim_time_never_at_state_0():
    d = PlantDiagnostics(0.01, 1.0, realtime=False)
    assert d.every == 100
    assert [k for k in range(0, 501) if d.due(k)] == [100, 200, 300, 400, 500]
    fast = PlantDiagnostics(0.01, 0.001, realtime=False)  # shorter than a period: every period
    assert fast.every == 1 and not fast.due(0) and fast.due(1) and fast.due(2)


def test_the_level_from_a_supervisor_report():
    cfg = load_twin_config(overrides={"wob_kn": 191.0})
    sup = Supervisor(cfg, cfg.controller.control_period_s)
    rt, ls = PlantDiagnostics(sup.period_s, 1.0, realtime=True), PlantDiagnostics(sup.period_s, 1.0, realtime=False)
    assert rt.level(sup.report({"dmm_jitter_p99_ms": 0.0})) == (OK, "running")
    assert rt.level(sup.report({"dmm_jitter_p99_ms": 3.0}))[0] == WARN
    assert ls.level(sup.report({"dmm_jitter_p99_ms": 3.0})) == (OK, "running")
    sup.trip("no torque_cmd reply within 0.5 s")
    assert ls.level(sup.report({"dmm_jitter_p99_ms": 0.0})) == (WARN, "fallback 'internal': controller silent")
    sup.set_conflict("2 matched at the start")
    level, message = ls.level(sup.report({"dmm_jitter_p99_ms": 0.0}))
    assert level == ERROR and message.startswith("more than one publisher on top_drive/torque_cmd (2 matched")
    sup.set_fault("numerical blow-up")
    assert ls.level(sup.report({"dmm_jitter_p99_ms": 0.0}))[1].startswith("fault: numerical blow-up at t = ")


def test_the_levels_are_diagnostic_status_bytes():
    msg = pytest.importorskip("diagnostic_msgs.msg")
    s = msg.DiagnosticStatus
    assert (bytes([OK]), bytes([WARN]), bytes([ERROR])) == (s.OK, s.WARN, s.ERROR)
