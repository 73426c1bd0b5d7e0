"""Parameter recovery: logs made by the twin with known parameters calibrate back.

Truth: the bit-rock shape of Table 2 (a1..a3) and the coupled process of Table 3
(nu1 = 0.3220, nu2 = 0.0368, a0m = 0.2150). In the stochastic twin the bit-rock a0 is
A0(t) = a0m (h + H)^2 with E[(h + H)^2] = 1, so the deterministic fit of a stochastic
stick-slip log recovers a0 ~ a0m, not Table 2's 0.2290 (which only the deterministic twin
uses).

Tolerances, and why (measured over seeds 0-9 of 180 s logs with the sample-bag noise, see
docs/calibration.md):

* nu1, nu2: 4 sigma of the MLE's asymptotic standard deviation (Var beta1 = (1 - beta1^2)/n,
  checked against a Monte Carlo in test_calibration_core), which the calibrator writes as
  calibration.nu1_std / nu2_std (about 2.7 % and 1.2 % for 3 minutes), plus 1 % for what
  the OU simplification leaves out (w_b fluctuates around Omega; sensor noise on TOB adds
  white noise to H_exp). Observed: nu1 -3 % .. +4 %, nu2 -0.7 % .. +1.7 %.
* a0 (vs a0m) and a0m: 2.5 % (3 % for the one-minute ROS logs). a0m = mean(T_exp / (W R
  f_hat(w))) does not depend on a0_hat, only on the fitted curve shape f_hat near Omega,
  whose error the binning leaves at ~1 %. Observed: a0 -0.8 .. -0.2 %, a0m -1.0 .. +0.2 %.
* the fitted curve a0 f(w; a1..a3) against the true a0m f(w): 6 % at worst over
  1..25 rad/s and 1.5 % on average (observed 0.9-4.4 % and -0.1..+0.7 %).
* a1, a2, a3 one by one: 30 %, 12 %, 20 %. They are weakly identified: the pair a2/a3 trades
  off along the curve, and the 0.27 rad/s intervals around the peak at 1/sqrt(a3) = 0.49
  rad/s bias them (alone ~1-4 %). Observed: a1 -17 .. +14 %, a2 -6.5 .. +1 %, a3 -14 .. -1.6 %.
"""

from __future__ import annotations

import importlib.util
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drill_twin.cli import main
from drill_twin.cli.calibrate import read_calibration
from drill_twin.config import TABLE3, BitRockParams
from drill_twin.core.bitrock import friction_shape
from drill_twin.io.bags import read_float_series, write_float_bag

ROOT = Path(__file__).resolve().parent.parent
BAGS = ROOT / "bags"
TABLE2 = BitRockParams()


def _load_generator():
    spec = importlib.util.spec_from_file_location("make_sample_bags", BAGS / "make_sample_bags.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def check_recovery(p: dict, a0_tol: float = 0.025) -> None:
    fit = BitRockParams(*(p[k] for k in ("a0", "a1", "a2", "a3")))
    assert abs(p["nu1"] - TABLE3.nu1) < 4 * p["calibration.nu1_std"] + 0.01 * TABLE3.nu1, p
    assert abs(p["nu2"] - TABLE3.nu2) < 4 * p["calibration.nu2_std"] + 0.01 * TABLE3.nu2, p
    assert p["a0m"] == pytest.approx(TABLE3.a0m, rel=a0_tol)
    assert p["a0"] == pytest.approx(TABLE3.a0m, rel=a0_tol)
    w = np.linspace(1.0, 25.0, 300)
    err = fit.a0 * friction_shape(w, fit) / (TABLE3.a0m * friction_shape(w, TABLE2)) - 1
    assert np.max(np.abs(err)) < 0.06 and abs(np.mean(err)) < 0.015
    assert p["a1"] == pytest.approx(TABLE2.a1, rel=0.30)
    assert p["a2"] == pytest.approx(TABLE2.a2, rel=0.12)
    assert p["a3"] == pytest.approx(TABLE2.a3, rel=0.20)
    assert p["calibration.iterations"] == 2


def calibrate(tmp: Path, ss: Path, st: Path, *extra: str) -> dict:
    out = tmp / "calibrated.yaml"
    assert main(["calibrate", "--stick-slip", str(ss), "--steady", str(st), "--out", str(out), *extra]) == 0
    return read_calibration(out)


def test_sample_bags_recover_tables_2_and_3(tmp_path: Path) -> None:
    p = calibrate(tmp_path, BAGS / "sample_stick_slip_245kn", BAGS / "sample_steady_191kn")
    check_recovery(p)
    assert p["calibration.rpm"] == pytest.approx(120.0, rel=0.002)
    assert p["calibration.wob_kn_stick_slip"] == pytest.approx(245.0, abs=0.1)
    assert p["calibration.wob_kn_steady"] == pytest.approx(191.0, abs=0.1)


@pytest.mark.slow
def test_fresh_logs_from_simulate_recover(tmp_path: Path) -> None:
    """Other seeds than the shipped bags: simulate() -> sensor noise -> write_float_bag -> calibrate."""
    gen = _load_generator()
    ss = write_float_bag(tmp_path / "ss", gen.make_log(245.0, seed=21, duration_s=180.0))
    st = write_float_bag(tmp_path / "st", gen.make_log(191.0, seed=22, duration_s=180.0))
    check_recovery(calibrate(tmp_path, ss, st, "--rpm", "120"))


@pytest.mark.slow
def test_shipped_bags_are_what_the_generator_makes(tmp_path: Path) -> None:
    """bags/README.md says how the sample logs were made; regenerate one and compare.

    The generator is the step (IEEE operations only, counter-based normals) and numpy's seeded
    normals, so any CPU makes the same bits (docs/testing.md, "Portability"); 1e-6 is far above
    that and far below what a changed model, seed or noise level gives (a stick-slip log is
    chaotic: any change moves the samples by O(1) within seconds)."""
    gen = _load_generator()
    name, wob, seed = gen.LOGS[1]
    fresh = gen.make_log(wob, seed, duration_s=180.0)
    shipped = read_float_series(BAGS / name, list(fresh))
    for topic, (t_ns, values) in fresh.items():
        np.testing.assert_array_equal(shipped[topic].t_ns, t_ns)
        np.testing.assert_allclose(shipped[topic].values, values, rtol=1e-6, atol=1e-6)


def _recorded_run(out: Path, wob: float, seed: int, env: dict[str, str]) -> subprocess.Popen:
    """``drill-twin up`` (plant_node + controller_node, lock-step, 90 s), recorded by the real recorder_node;
    a patient plant (a reply waited for up to 5 s: the run is exact on a loaded machine too)."""
    cmd = [sys.executable, "-m", "drill_twin", "up", "--duration", "90", "--record", str(out),
           "--topics", "dmm/bit_speed", "dmm/tob", "dmm/wob", "-p", f"wob_kn:={wob!r}", "-p", "stochastic:=true",
           "-p", f"seed:={seed}", "-p", "reply_timeout_s:=5.0"]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


@pytest.mark.slow
@pytest.mark.ros
def test_recovery_through_the_real_recorder(tmp_path: Path, ros_env: dict[str, str],
                                            second_domain_env: dict[str, str]) -> None:
    """A real closed-loop run (plant_node + controller_node over DDS, lock-step, sampled
    100 Hz stiff controller) recorded by the real recorder_node, calibrated back.
    90 s each; the first 30 s (spin-up from rest) are skipped, leaving one minute, so the
    nu tolerances (4 sigma) are about sqrt(3) wider than for the 3-minute sample bags.
    The two twins run at the same time, each in a ROS domain of its own (lock-step: their samples
    and the bags do not depend on the wall clock, nor on what else runs)."""
    from drill_twin.cli.up import closed_loop

    bags = {}
    # Seeds 11 and 12 until the counter-based stream. Under it seed 11 stays out of stick-slip for the first
    # minute at 245 kN (1 seed in 12 does) and seed 12 falls into stick-slip at 191 kN (2 in 24), logs the
    # calibrator rightly refuses (measured with simulate over seeds 8-19 and 0-23). The stochastic twin does both.
    runs = {}
    try:
        for (key, wob, seed), env in zip((("ss", 245.0, 13), ("st", 191.0, 14)), (ros_env, second_domain_env)):
            bags[key] = tmp_path / key
            runs[key] = _recorded_run(bags[key], wob, seed, env)
        for key, run in runs.items():
            out, _ = run.communicate(timeout=600)
            assert run.returncode == 0, f"{key}: {out[-3000:]}"
    finally:
        for run in runs.values():
            if run.poll() is None:
                os.killpg(run.pid, signal.SIGINT)
                run.wait(60)
    # the recorder stamps receive (sim) time; the DMM samples at a fixed 50 Hz
    p = calibrate(tmp_path, bags["ss"], bags["st"], "--skip-s", "30", "--sample-rate-hz", "50", "--rpm", "120")
    check_recovery(p, a0_tol=0.03)
    assert p["calibration.samples_steady"] >= 2900
    assert math.isclose(p["calibration.dt_s"], 0.02, rel_tol=1e-9)
    # plant_node and controller_node take the calibrated file as --params-file (extra
    # calibration.* keys included) and run the calibrated twin
    res = closed_loop("stiff", "lockstep", 5.0, str(tmp_path / "calibrated.yaml"), {"wob_kn": 191.0}, None, env=ros_env)
    assert res.exit_code == 0 and res.report is not None and res.report["complete"], res
