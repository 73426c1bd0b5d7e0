"""An OU check that could not be made says so: a short steady window at a low rate (3 s at
50 Hz) leaves too few samples to refit at 2x and 4x decimation; the calibrator then prints a
``warning:`` that the check is inconclusive, why, and that the fluctuation may not be OU-like,
and never "consistent"."""

from __future__ import annotations

from pathlib import Path

import pytest

from drill_twin.cli import main
from drill_twin.cli.calibrate import read_calibration

ROOT = Path(__file__).resolve().parent.parent


def test_short_steady_window_is_inconclusive_not_consistent(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c.yaml"
    rc = main(["calibrate", "--stick-slip", str(ROOT / "bags" / "sample_stick_slip_245kn"),
               "--steady", str(ROOT / "bags" / "sample_steady_191kn"), "--steady-window", "10:13",
               "--min-samples", "100", "--out", str(out), "--report", str(tmp_path / "report")])
    text = capsys.readouterr().out
    assert rc == 0
    assert "consistent" not in text
    lines = [ln for ln in text.splitlines() if "inconclusive" in ln]
    assert len(lines) == 1 and lines[0].startswith("warning: ")
    assert "2x: 75 samples at 25 Hz are too few to refit" in lines[0]
    assert "may not be Ornstein-Uhlenbeck-like" in lines[0]
    meta = read_calibration(out)
    assert meta["calibration.ou_like"] is False and meta["calibration.ou_check.inconclusive"] is True
    assert meta["calibration.ou_check.factors"] == "1"
    # the report's summary and its figure title give the same verdict: inconclusive, not "NOT OU-like"
    summary = (tmp_path / "report" / "summary.txt").read_text()
    ou = [ln for ln in summary.splitlines() if "OU check:" in ln]
    assert len(ou) == 1 and "inconclusive" in ou[0] and "NOT" not in ou[0], ou
