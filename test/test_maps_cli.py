"""``drill-twin severity-map``: bad input fails in one line before any work; Ctrl-C + --resume.

The resume test uses a real subprocess and a real SIGINT, then checks the resumed run's
CSV is byte-identical to an uninterrupted run's.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import drill_twin.maps as maps
from drill_twin.cli import main

QUICK = ["--rpm", "120", "--wob-kn", "191:245:2", "--duration", "4", "--window", "2", "--no-progress"]


@pytest.fixture
def no_work(monkeypatch):
    """Any simulation started counts as a failure: errors must come first."""

    def boom(*a, **k):  # pragma: no cover - only called on failure
        raise AssertionError("work started before the input was checked")

    monkeypatch.setattr(maps, "compute_point", boom)


def _bad_file(tmp_path: Path) -> Path:
    p = tmp_path / "bad_cp.yaml"
    p.write_text("nu1: 0.01\nnu2: 0.2\na0m: 0.22\n")  # sqrt(2 nu1) = 0.141 < nu2
    return p


@pytest.mark.parametrize("extra,word", [
    (["--rpm", "200:40:5"], "reversed"),
    (["--rpm", "40:200:0"], "empty"),
    (["--wob-kn", "100:100:4"], "empty"),
    (["--wob-kn", "x"], "A:B:N"),
    (["--stochastic", "table3", "--realizations", "0"], "realizations"),
    (["--stochastic", "table3", "--percentile", "0"], "percentile"),
    (["--stochastic", "table3", "--percentile", "100.01"], "percentile"),
    (["--stochastic", "BADFILE"], "nu2"),
    (["--stochastic", "no_such_file.yaml"], "not found"),
    (["--window", "10"], "window"),
    (["--config", "no_such.yaml"], "not found"),
    (["--workers", "0"], "workers"),
])
def test_bad_input_one_line_nonzero_before_work(tmp_path, capsys, no_work, extra, word):
    extra = [str(_bad_file(tmp_path)) if e == "BADFILE" else e for e in extra]
    out = tmp_path / "out"
    rc = main(["severity-map", *QUICK, "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and word in err
    assert not (out / "points.jsonl").exists()


def test_unwritable_out_dir(tmp_path, capsys, no_work):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    rc = main(["severity-map", *QUICK, "--out", str(blocker / "sub")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "not writable" in err


@pytest.mark.slow
def test_console_script_exit_code(tmp_path):
    r = subprocess.run([sys.executable, "-m", "drill_twin", "severity-map", *QUICK, "--rpm", "9:1:3",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "reversed" in r.stderr


def test_compare_writes_overlay(tmp_path, capsys):
    for c in ("stiff", "softspeed"):
        assert main(["severity-map", "--controller", c, "--rpm", "80:120:2", "--wob-kn", "191:245:2",
                     "--duration", "4", "--window", "2", "--no-progress", "--workers", "1",
                     "--out", str(tmp_path / c)]) == 0
    png = tmp_path / "cmp.png"
    assert main(["severity-map", "compare", str(tmp_path / "stiff"), str(tmp_path / "softspeed"),
                 "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000
    assert main(["severity-map", "compare", str(tmp_path / "stiff"), str(tmp_path / "nope")]) == 2
    assert "no severity map" in capsys.readouterr().err


@pytest.mark.slow
def test_ctrl_c_keeps_points_and_resume_matches_uninterrupted_run(tmp_path):
    # 20 points of ~0.15 s each: after the second is logged, the other 18 take seconds (the
    # SIGINT below lands long before the run could end by itself)
    args = ["severity-map", "--rpm", "60:160:5", "--wob-kn", "150:300:4", "--stochastic", "table3",
            "--realizations", "48", "--duration", "40", "--window", "10", "--seed", "5", "--workers", "1"]
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "drill_twin", *args, "--out", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    points = out / "points.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if points.exists() and points.read_text().count("\n") >= 2:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    kept = points.read_text().count("\n")
    assert 2 <= kept < 20 and f"{kept} of 20 grid points kept" in err
    assert len((out / "severity.csv").read_text().splitlines()) == 1 + kept  # the partial map is written too

    r = subprocess.run([sys.executable, "-m", "drill_twin", *args, "--out", str(out), "--resume", "--no-progress"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "already done" not in r.stderr  # --no-progress is quiet
    ref = tmp_path / "ref"
    assert main([*args, "--out", str(ref), "--no-progress"]) == 0
    assert (out / "severity.csv").read_bytes() == (ref / "severity.csv").read_bytes()
    assert points.read_text().count("\n") == 20  # nothing was computed twice
