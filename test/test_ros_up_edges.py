"""`drill-twin up` edge cases a hostile run found."""

from __future__ import annotations

import subprocess

import pytest

from rosutil import PY

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("timeout_args", [["-p", "startup_timeout_s:=1.0"], ["--startup-timeout", "1"]])
def test_up_with_no_controller_ever_matched_says_so_and_exits_non_zero(ros_env, timeout_args):
    """The plant waits the start-up timeout it is given (by -p or by up's own option, not up's 60 s
    default), finds no controller, runs on its fallback, and up says so and exits 1."""
    r = subprocess.run([PY, "-m", "drill_twin", "up", "--controller", "none", "--duration", "1", *timeout_args],
                       env=ros_env, capture_output=True, text=True, timeout=120)
    out = r.stdout + r.stderr
    assert r.returncode == 1, out[-3000:]
    assert "no controller after 1 s: starting on the fallback" in out, out[-3000:]
    assert "FAULT: no controller was ever matched" in out and "internal loop's, not the controller's" in out


@pytest.mark.parametrize("args, error", [(["--startup-timeout", "-1"], "error: --startup-timeout = -1 is outside"),
                                         (["-p", "startup_timeout_s:=-3"], "error: startup_timeout_s must be in"),
                                         (["-p", "startup_timeout_s:=soon"], "error: startup_timeout_s must be a number"),
                                         (["--rt-priority", "5"], "error: --rt-priority applies to --mode realtime"),
                                         (["--mode", "realtime", "--rt-priority", "0"],
                                          "error: --rt-priority = 0 is outside [1, 99]")])
def test_up_startup_timeout_out_of_range_is_one_error_line(capsys, args, error):
    from drill_twin.cli import main

    assert main(["up", "--duration", "1", *args]) == 2  # before any node starts
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(error), lines


def test_up_record_into_an_existing_directory_is_one_error_line(tmp_path, ros_env):
    d = tmp_path / "exists"
    d.mkdir()
    r = subprocess.run([PY, "-m", "drill_twin", "up", "--duration", "1", "--record", str(d)], env=ros_env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: --record") and "exists already" in lines[0], r.stderr
    assert list(d.iterdir()) == []  # nothing started, nothing written


def test_up_summary_prints_unsolicited_replies_hand_overs_and_a_lost_controller():
    from drill_twin.cli.up import external_lost, format_report

    r = {"severity": 0.5, "severity_window_s": 10.0, "sim_time_s": 10.0, "wall_s": 10.0, "realtime_factor": 1.0,
         "mode": "realtime", "wob_kn": 245.0, "set_speed_rpm": 120.0, "watchdog_trips": 0, "rejected_commands": 0,
         "deadline_misses": 0, "dmm_jitter_p50_ms": 0.1, "dmm_jitter_p99_ms": 1.0, "dmm_jitter_max_ms": 2.0,
         "dmm_missed_periods": 0, "late_commands": 3, "unsolicited_replies": 7, "bridged_periods": 12,
         "handovers": 1, "degraded_s": 1.5, "degraded": None, "fallback_s": 2.0, "controller_matched": True}
    text = format_report(r)
    assert "warning: 7 unsolicited torque_cmd replies" in text
    assert "12 periods bridged by the fallback, 1 hand-overs to the internal speed loop (1.50 s on it)" in text
    assert external_lost(r) is None and "FAULT" not in text
    lost = {**r, "fallback_s": 6.0}
    assert "6.0 s of 10.0 s on the plant's fallback" in external_lost(lost) and "FAULT: " in format_report(lost)
