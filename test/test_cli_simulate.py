"""``drill-twin simulate`` as a user runs it: real subprocesses, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

EXE = [sys.executable, "-m", "drill_twin"]


def _run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*EXE, *args], capture_output=True, text=True, timeout=120, cwd=cwd)


@pytest.mark.slow
def test_json_severity_and_outputs(tmp_path):
    r = _run("simulate", "--controller", "stiff", "--rpm", "120", "--wob-kn", "245", "--duration", "40",
             "--json", "--plot", str(tmp_path / "p.png"), "--csv", str(tmp_path / "t.csv"))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["severity"] > 0.8 and out["controller"] == "stiff"
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert lines[0].startswith("t_s,bit_speed_rad_s") and len(lines) == 4002


@pytest.mark.slow
def test_stochastic_seeded_json_is_reproducible():
    a = _run("simulate", "--duration", "10", "--stochastic", "table3", "--seed", "3", "--json")
    b = _run("simulate", "--duration", "10", "--stochastic", "table3", "--seed", "3", "--json")
    assert a.returncode == 0, a.stderr
    assert json.loads(a.stdout) == json.loads(b.stdout)


@pytest.mark.parametrize(("args", "needle"), [
    (["--controller", "pid"], "invalid choice 'pid'"),
    (["--wob-kn", "-10"], "--wob-kn = -10 is outside [0, 2000] [kN]"),
    (["--rpm", "0"], "--rpm = 0 is outside (0, 400] [rpm]"),
    (["--duration", "-1"], "--duration = -1 is outside (0, 100000] [s]"),
    (["--stochastic", "BADFILE"], "stochastic parameters file not found: BADFILE"),
    (["--config", "/nonexistent.yaml"], "config file not found"),
    (["--control-rate-hz", "0.1"], "--control-rate-hz = 0.1 is outside [1, 1000] [Hz]"),
])
def test_user_mistakes_get_one_line(args, needle):
    r = _run("simulate", "--duration", "5", *args)
    assert r.returncode == 2
    assert needle in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "Traceback" not in r.stderr


def test_nu2_too_large_file(tmp_path):
    f = tmp_path / "cp.yaml"
    f.write_text("nu1: 0.01\nnu2: 0.5\na0m: 0.2\n")
    r = _run("simulate", "--duration", "5", "--stochastic", str(f))
    assert r.returncode == 2 and "sqrt(2 nu1)" in r.stderr and len(r.stderr.splitlines()) == 1
