"""The twin of *your* rig: the documented workflow on the shipped synthetic lab-rig log.

``bags/rig_lab_log.csv`` is made by ``bags/make_rig_log.py``, a lab-rig simulator written
separately from the twin (Karnopp stick/slip with an exponential Stribeck pad, semi-implicit
Euler at 10 kHz, coloured 3 Hz friction noise, Butterworth sensor filters, clockwise-negative
DAQ in rpm / N m / N / ms). The workflow of docs/calibration.md: ``bag import`` with DAQ
headers, ``calibrate --law auto`` with two windows of the one log, ``--string
config/rig_lab.yaml``, ``--validate`` and ``--report``; the output then runs as the twin.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from drill_twin.cli import main
from drill_twin.cli.calibrate import read_calibration
from drill_twin.config import load_params, twin_config

ROOT = Path(__file__).resolve().parent.parent
CSV = ROOT / "bags" / "rig_lab_log.csv"
WINDOWS = ("--stick-slip-window", "20:40", "--steady-window", "4:15")
TOPICS = ("--bit-speed-topic", "dmm/bit_speed", "--tob-topic", "dmm/tob", "--wob-topic", "dmm/wob",
          "--bit-speed-unit", "rpm")


def _generator():
    spec = importlib.util.spec_from_file_location("make_rig_log", ROOT / "bags" / "make_rig_log.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def rig_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rig") / "rig_bag"
    assert main(["bag", "import", str(CSV), "--out", str(out), "--time-unit", "ms",
                 "--rename", "Bit Speed [rpm]=dmm/bit_speed", "--rename", "Torque on Bit [N m]=dmm/tob",
                 "--rename", "WOB [N]=dmm/wob"]) == 0
    return out


@pytest.fixture(scope="module")
def calibrated(rig_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, Path]:
    import contextlib
    import io

    d = tmp_path_factory.mktemp("rigcal")
    out, rep = d / "rig_calibrated.yaml", d / "report"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["calibrate", "--stick-slip", str(rig_bag), *WINDOWS, *TOPICS, "--law", "auto",
                   "--string", str(ROOT / "config" / "rig_lab.yaml"), "--out", str(out), "--validate",
                   "--validate-runs", "2", "--report", str(rep)])
    assert rc == 0, buf.getvalue()
    return out, buf.getvalue(), rep


@pytest.mark.slow
def test_shipped_log_is_what_the_generator_makes(tmp_path: Path) -> None:
    gen = _generator()
    assert CSV.stat().st_size < 2_000_000
    fresh = gen.write_csv(gen.make_rig_log(), tmp_path / "fresh.csv")
    assert fresh.read_bytes() == CSV.read_bytes()


def test_rig_log_has_the_properties_of_a_real_one(rig_bag: Path) -> None:
    from drill_twin.io.bags import read_float_series

    s = read_float_series(rig_bag, ["dmm/bit_speed", "dmm/tob", "dmm/wob"])
    w = s["dmm/bit_speed"].values
    assert np.median(w) < 0  # clockwise-negative
    assert np.mean(np.diff(s["dmm/bit_speed"].t_ns)) == pytest.approx(1e6)  # 1 kHz
    late = s["dmm/bit_speed"].t_ns > 20e9
    assert np.mean(w[late] > 0.05) > 0.02  # the stuck bit reads slightly positive (= negative speed) at times
    assert 0.3 < -np.median(s["dmm/tob"].values) < 5.0 and 250 < np.median(s["dmm/wob"].values) < 800  # lab scale


@pytest.mark.slow
def test_calibration_picks_the_static_friction_law_near_the_truth(calibrated: tuple[Path, str, Path]) -> None:
    out, text, _rep = calibrated
    truth = _generator().TRUTH
    p = read_calibration(out)
    assert p["bitrock_law"] == "stribeck" and p["calibration.law_selection"] == "auto (BIC)"
    assert p["calibration.compare.stribeck.bic"] < p["calibration.compare.eq5.bic"]
    # the stick-slip fit against the pad's truth: the friction curve over the logged slip speeds
    # (measured: within 5.3 % at worst, 0.2 % on average over 0.3..6.5 rad/s; mu_c and the viscous
    # term trade off along the curve, so they are not judged one by one), and the static level
    from drill_twin.config import BitRockParams
    from drill_twin.core.bitrock import bit_torque

    coef = {k: p[f"calibration.stick_slip_fit.{k}"] for k in ("mu_s", "mu_c", "v_s_rad_s", "viscous_s_rad")}
    w = np.linspace(0.3, 6.5, 60)
    true_mu = truth["mu_c"] + (truth["mu_s"] - truth["mu_c"]) * np.exp(-w / truth["v_s_rad_s"]) + truth["viscous_s_rad"] * w
    err = np.asarray(bit_torque(w, 1.0, 1.0, BitRockParams(law="stribeck", **coef))) / true_mu - 1
    assert np.max(np.abs(err)) < 0.10 and abs(np.mean(err)) < 0.02, err
    assert coef["mu_s"] == pytest.approx(truth["mu_s"], rel=0.10)
    assert p["calibration.residual_rms_rel"] < 0.15
    # what the output records: R, the string file, the windows, the units, the law
    assert p["calibration.bit_radius_m"] == 0.025
    assert p["string_config_file"].endswith("config/rig_lab_string.yaml") and Path(p["string_config_file"]).is_absolute()
    assert p["calibration.stick_slip_window_s"].startswith("20:") and p["calibration.steady_window_s"] == "4:15"
    assert p["calibration.units.bit_speed"] == "rpm" and p["calibration.sign_stick_slip"] == -1.0
    assert "clockwise-negative" in text
    # the rig's coloured friction noise is not OU: said, with the spread
    warn = [ln for ln in text.splitlines() if ln.startswith("warning:") and "not Ornstein-Uhlenbeck-like" in ln]
    assert warn and "decimation" in warn[0] and "spread" in warn[0]
    assert p["calibration.ou_like"] is False


@pytest.mark.slow
def test_validation_runs_the_users_rig_side_by_side(calibrated: tuple[Path, str, Path]) -> None:
    _out, text, _rep = calibrated
    assert "calibrated twin of" in text and "rig_lab_string.yaml" in text and "PACKAGED" not in text
    block = text[text.index("stick-slip log"):]
    for label in ("severity [-]", "stick-slip period (spectral peak) [s]", "bit speed mean [rpm]",
                  "bit speed std [rpm]", "time stuck"):
        assert label in block
    ss_block = block[block.index("validation:"):]
    ss_block = ss_block[: ss_block.index("steady log")]
    assert "verdict: the twin reproduces this log" in ss_block, ss_block
    import re

    line = [ln for ln in ss_block.splitlines() if "stick-slip period" in ln][0]
    m = re.search(r"\[s\]\s+([\d.]+)\s+([\d.]+) \+-", line)
    assert m, line
    log_t, twin_t = float(m.group(1)), float(m.group(2))
    assert 0.3 < log_t < 0.7 and twin_t == pytest.approx(log_t, rel=0.25)


@pytest.mark.slow
def test_report_has_the_fit_csv_residuals_and_acf(calibrated: tuple[Path, str, Path]) -> None:
    out, _text, rep = calibrated
    names = {p.name for p in rep.iterdir()}
    assert {"bitrock_fit.csv", "bitrock_residuals.png", "acf.png", "tob_vs_bit_speed.png", "summary.txt"} <= names
    fit = np.genfromtxt(rep / "bitrock_fit.csv", delimiter=",", names=True)
    assert fit.dtype.names[:3] == ("bit_speed_rad_s", "tob_log_nm", "tob_model_nm")
    rms = math.sqrt(np.mean((fit["tob_model_nm"] - fit["tob_log_nm"]) ** 2)) / np.mean(np.abs(fit["tob_log_nm"]))
    assert rms == pytest.approx(read_calibration(out)["calibration.residual_rms_rel"], rel=1e-6)
    summary = (rep / "summary.txt").read_text()
    assert "stribeck" in summary and "eq5" in summary and "linear" in summary and "NOT Ornstein" in summary


@pytest.mark.slow
def test_the_output_runs_as_the_twin(calibrated: tuple[Path, str, Path], tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    out, _t, _r = calibrated
    cfg = twin_config(load_params(out))
    assert cfg.bitrock.law == "stribeck" and cfg.string.bit_radius_m == 0.025 and cfg.string.ir_kg_m2 == 1.2
    assert cfg.stochastic is not None and cfg.wob_kn == pytest.approx(0.7)
    assert main(["simulate", "--config", str(out), "--duration", "5"]) == 0
    capsys.readouterr()


@pytest.mark.slow
def test_validate_without_the_rig_says_so_loudly(rig_bag: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["calibrate", "--stick-slip", str(rig_bag), "--stick-slip-window", "20:40", *TOPICS, "--law", "stribeck",
               "--bit-radius-m", "0.025", "--out", str(tmp_path / "c.yaml"), "--validate", "--validate-runs", "1",
               "--validate-duration", "10"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "warning: --validate simulates the PACKAGED 5.2 km field string" in text and "--string FILE" in text
    assert "the twin DIFFERS from this log" in text  # a 5 km string is not the lab rig
