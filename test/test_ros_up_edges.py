"""`drill-twin up` edge cases a hostile run found (issue 16, part 8)."""

from __future__ import annotations

import subprocess

import pytest

from rosutil import PY

pytestmark = pytest.mark.ros


def test_up_with_no_controller_ever_matched_says_so_and_exits_non_zero(ros_env):
    r = subprocess.run([PY, "-m", "drill_twin", "up", "--controller", "none", "--duration", "1",
                        "-p", "startup_timeout_s:=1.0"], env=ros_env, capture_output=True, text=True, timeout=120)
    out = r.stdout + r.stderr
    assert r.returncode == 1, out[-3000:]
    assert "FAULT: no controller was ever matched" in out and "internal loop's, not the controller's" in out


def test_up_record_into_an_existing_directory_is_one_error_line(tmp_path, ros_env):
    d = tmp_path / "exists"
    d.mkdir()
    r = subprocess.run([PY, "-m", "drill_twin", "up", "--duration", "1", "--record", str(d)], env=ros_env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: --record") and "exists already" in lines[0], r.stderr
    assert list(d.iterdir()) == []  # nothing started, nothing written
