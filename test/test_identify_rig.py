"""The rig's string identified from its logs.

The log is made by ``bags/make_rig_log.py``'s surface variant, a lab-rig simulator that uses
nothing of drill_twin (Karnopp stick/slip on a Stribeck pad, coloured 3 Hz friction noise,
semi-implicit Euler at 10 kHz), with what a DAQ adds: every sensor low-pass filtered with its
*own* filter (bit speed 2nd order 25 Hz, TOB 1st order 20 Hz, top speed 1st order 40 Hz, top
torque 2nd order 60 Hz), noise, a 0.5 % gain error of the top-speed sensor, clockwise-negative,
rpm / N m / N, 1 kHz. Its truth: shaft 22.9 N m/rad, disk 0.12 kg m^2, shaft damping
0.15 N m s/rad, motor + flywheel 1.2 kg m^2.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from drill_twin.cli import main
from drill_twin.cli.calibrate import read_calibration
from drill_twin.config import load_params, twin_config

ROOT = Path(__file__).resolve().parent.parent
TOPICS = ("--stick-slip-window", "20:40", "--bit-speed-unit", "rpm", "--law", "stribeck",
          "--string", str(ROOT / "config" / "rig_lab.yaml"))
SURFACE = ("--top-speed-topic", "top_drive/speed", "--top-speed-unit", "rpm")


def _generator():
    spec = importlib.util.spec_from_file_location("make_rig_log", ROOT / "bags" / "make_rig_log.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def run_cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(list(argv))
        except SystemExit as e:  # argparse's errors (a flag's type): one line, exit 2
            rc = e.code
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def surface_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The DAQ's columns as a rosbag2 bag (topics named as a user would with `bag import --rename`)."""
    from drill_twin.io.bags import write_float_bag

    gen = _generator()
    cols = gen.make_surface_log()
    t_ns = cols["Time [ms]"].astype(np.int64) * 1_000_000
    names = {"Bit Speed [rpm]": "dmm/bit_speed", "Torque on Bit [N m]": "dmm/tob", "WOB [N]": "dmm/wob",
             "Top Speed [rpm]": "top_drive/speed", "Top Torque [N m]": "top_drive/torque"}
    out = tmp_path_factory.mktemp("surface") / "rig_surface"
    return write_float_bag(out, {topic: (t_ns, np.asarray(cols[col], float)) for col, topic in names.items()})


@pytest.fixture(scope="module")
def identified(surface_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("ident") / "rig_identified.yaml"
    rc, text, err = run_cli("calibrate", "--stick-slip", str(surface_bag), *TOPICS, "--identify-string", *SURFACE,
                            "--top-torque-topic", "top_drive/torque", "--out", str(out))
    assert rc == 0, text + err
    return out, text


def test_the_generator_keeps_the_shipped_columns() -> None:
    """The surface channels are drawn after the DAQ's: the shipped log's columns are unchanged."""
    gen = _generator()
    a, b = gen.make_rig_log(duration_s=2.0), gen.make_surface_log(duration_s=2.0)
    for h in gen.HEADER:
        assert np.array_equal(a[h], b[h])
    assert set(gen.SURFACE_HEADER) <= set(b)


@pytest.mark.slow
def test_identified_string_recovers_the_rig(identified: tuple[Path, str]) -> None:
    from drill_twin.core.string import build_model

    gen = _generator()
    out, text = identified
    truth = gen.RIG
    cfg = twin_config(load_params(out))
    model = build_model(cfg.string)
    assert model.n == 2  # top, bit: one shaft element
    k, J = float(model.stiffness[0]), float(model.inertia[-1])
    c = float(model.beta * k)
    assert k == pytest.approx(truth["k_shaft_nm_rad"], rel=0.10)
    assert J == pytest.approx(truth["j_disk_kg_m2"], rel=0.10)
    assert c == pytest.approx(truth["c_shaft_nms_rad"], rel=0.10)
    assert model.alpha == 0.0
    meta = read_calibration(out)
    # both fits are reported and both recover stiffness and inertia within 10 %
    for fit in ("ee", "oe"):
        assert meta[f"calibration.identify.{fit}.k_nm_rad"] == pytest.approx(truth["k_shaft_nm_rad"], rel=0.10)
        assert meta[f"calibration.identify.{fit}.j_bit_kg_m2"] == pytest.approx(truth["j_disk_kg_m2"], rel=0.10)
        assert 0.5 < meta[f"calibration.identify.{fit}.r2"] <= 1.0
    assert meta["calibration.identify.ee.k_std"] > 0 and meta["calibration.identify.oe.k_std"] > 0
    # the top inertia from the top torque: within 15 % (-5 to -14 % over six seeded logs: the sensors'
    # unequal lags, fitted but not fully; docs/calibration.md)
    assert cfg.string.ir_kg_m2 == pytest.approx(truth["j_motor_kg_m2"], rel=0.15)
    assert 0.0 < meta["calibration.identify.top.delay_s"] < 0.01  # the bit channels lag more (25/20 Hz vs 40/60 Hz)
    assert "equation error: k = " in text and "output error:   k = " in text and "Ir = " in text
    assert text.count("R^2") >= 3 and text.count("+-") >= 7


def test_identified_twin_replays_the_log(identified: tuple[Path, str], surface_bag: Path) -> None:
    """Replayed along the logged top speed, the identified twin meets every validation tolerance."""
    out, _ = identified
    rc, text, err = run_cli("simulate", "--config", str(out), "--top-speed-from", str(surface_bag),
                            "--top-speed-unit", "rpm", "--log-window", "20:40", "--validate", "--json")
    assert rc == 0, err
    res = json.loads(text)
    assert res["validation"]["verdict"] is True, res["validation"]
    assert res["validation"]["rows"]["period_s"]["ok"] is True


def test_identified_file_runs_in_simulate_and_severity_map(identified: tuple[Path, str], tmp_path: Path) -> None:
    out, _ = identified
    rc, text, err = run_cli("simulate", "--config", str(out), "--duration", "4", "--json")
    assert rc == 0, err
    res = json.loads(text)
    assert math.isfinite(res["severity"]) and res["bit_speed_mean_rad_s"] > 0
    rc, text, err = run_cli("severity-map", "--config", str(out), "--rpm", "30:30:1", "--wob-kn", "0.7:0.7:1",
                            "--duration", "3", "--window", "1", "--out", str(tmp_path / "map"))
    assert rc == 0, text + err
    assert any((tmp_path / "map").iterdir())


def test_identified_file_runs_in_up(identified: tuple[Path, str], ros_env: dict[str, str]) -> None:
    from drill_twin.cli.up import closed_loop

    out, _ = identified
    res = closed_loop("stiff", "lockstep", 1.0, str(out), None, None, env=ros_env)
    assert res.exit_code == 0 and res.report is not None and res.report["complete"], res


@pytest.mark.slow
def test_without_top_torque_the_rig_inertia_is_kept_with_a_warning(surface_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "no_torque.yaml"
    rc, text, err = run_cli("calibrate", "--stick-slip", str(surface_bag), *TOPICS, "--identify-string", *SURFACE,
                            "--out", str(out))
    assert rc == 0, text + err
    assert "warning: the top inertia is not identified" in text
    assert twin_config(load_params(out)).string.ir_kg_m2 == 1.2  # config/rig_lab.yaml's
    assert "Ir = " not in text


@pytest.mark.parametrize("argv, words", [
    (("--identify-string",), ("--top-speed-topic",)),
    (("--identify-string", "--top-speed-topic", "no/such_topic"), ("no/such_topic", "top_drive/speed")),
    (("--identify-string", *SURFACE, "--identify-lowpass-hz", "-3"), ("--identify-lowpass-hz",)),
    (("--identify-string", "--top-speed-topic", "top_drive/speed", "--top-speed-unit", "rad/s"),
     ("--top-speed-unit", "rpm")),  # the log is in rpm: a top speed 9.5x the bit's
    (("--identify-string", *SURFACE, "--top-torque-topic", "dmm/wob"), ("top inertia",)),  # not a torque
    (("--identify-string", *SURFACE, "--sample-rate-hz", "1000"), ("--sample-rate-hz",)),
])
def test_bad_identification_input_is_one_error_line(surface_bag: Path, tmp_path: Path, argv: tuple[str, ...],
                                                     words: tuple[str, ...]) -> None:
    out = tmp_path / "x.yaml"
    rc, text, err = run_cli("calibrate", "--stick-slip", str(surface_bag), *TOPICS, *argv, "--out", str(out))
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert all(w in lines[0] for w in words), lines[0]
    assert "Traceback" not in err and not out.exists()


@pytest.fixture(scope="module")
def daq_columns() -> tuple[np.ndarray, ...]:
    """(t, top speed, bit speed, TOB) of the stick-slip window, SI, counter-clockwise positive."""
    cols = _generator().make_surface_log()
    t = cols["Time [ms]"] * 1e-3
    k = math.pi / 30
    m = (t >= 20) & (t < 40)
    return t[m], -cols["Top Speed [rpm]"][m] * k, -cols["Bit Speed [rpm]"][m] * k, -cols["Torque on Bit [N m]"][m]


@pytest.mark.slow
def test_equation_error_is_not_biased_by_the_sensor_filters(daq_columns: tuple[np.ndarray, ...]) -> None:
    """The common zero-phase low-pass keeps the fit within 3 % on the DAQ's columns, closer than a
    regression on the raw columns (no common filter), which the sensors' unequal filters bias."""
    from drill_twin.calibration.identify import equation_error_fit

    gen = _generator()
    k_true, j_true = gen.RIG["k_shaft_nm_rad"], gen.RIG["j_disk_kg_m2"]
    ee = equation_error_fit(*daq_columns)
    raw = equation_error_fit(*daq_columns, lowpass_hz=450.0)  # 0.9 Nyquist: no common filter
    assert ee.k == pytest.approx(k_true, rel=0.03) and ee.J == pytest.approx(j_true, rel=0.03)
    assert abs(ee.k / k_true - 1) < abs(raw.k / k_true - 1) and abs(ee.J / j_true - 1) < abs(raw.J / j_true - 1)
    assert ee.r2 > 0.99
    # the jackknife sigma is that of the noise, not of this bias: it is small against 3 %
    assert ee.k_std < 0.03 * ee.k and ee.J_std < 0.03 * ee.J


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_equation_error_holds_with_five_times_the_noise(daq_columns: tuple[np.ndarray, ...], seed: int) -> None:
    """Five times the DAQ's noise added (0.1 rad/s on both speeds, 0.2 N m on the TOB): the filtered
    fit stays within 5 % and explains the acceleration (R^2 > 0.99), where the raw regression's
    R^2 falls under 0.3 (the noise's derivative swamps it)."""
    from drill_twin.calibration.identify import equation_error_fit

    gen = _generator()
    t, wt, wb, tob = daq_columns
    rng = np.random.default_rng(seed)
    n = t.size
    noisy = (wt + 0.1 * rng.standard_normal(n), wb + 0.1 * rng.standard_normal(n), tob + 0.2 * rng.standard_normal(n))
    ee = equation_error_fit(t, *noisy)
    raw = equation_error_fit(t, *noisy, lowpass_hz=450.0)
    assert ee.k == pytest.approx(gen.RIG["k_shaft_nm_rad"], rel=0.05)
    assert ee.J == pytest.approx(gen.RIG["j_disk_kg_m2"], rel=0.05)
    assert ee.r2 > 0.99 and raw.r2 < 0.3


@pytest.mark.slow
def test_calibrate_validate_replays_the_identified_rig(surface_bag: Path, tmp_path: Path) -> None:
    """With --validate, the identified twin is run both ways beside the log: under its controller
    and driven by the logged top speed; both reproduce the stick-slip window."""
    out = tmp_path / "v.yaml"
    rc, text, err = run_cli("calibrate", "--stick-slip", str(surface_bag), *TOPICS, "--identify-string", *SURFACE,
                            "--out", str(out), "--validate", "--validate-runs", "1")
    assert rc == 0, text + err
    assert f"validation: the calibrated twin of {out.with_name('v.string.yaml')}" in text
    assert "against the twin replayed along the logged top speed" in text
    assert text.count("verdict: the twin reproduces this log") == 2, text


def test_a_long_string_is_identified_as_its_first_mode() -> None:
    """The packaged 5.2 km string (18 nodes, many modes), its stick-slip logged at 50 Hz: the one-mode
    fit's sqrt(k / J) is the string's first fixed-top mode within 2 % (k is then the mode's modal
    stiffness, above the static 1 / sum(1 / k_e), and J its modal inertia)."""
    from drill_twin.config import load_twin_config
    from drill_twin.calibration.identify import equation_error_fit
    from drill_twin.core.simulate import simulate
    from drill_twin.core.string import build_model, modal_analysis

    cfg = load_twin_config(continuous=True, overrides={"wob_kn": 245.0})
    res = simulate(cfg, 150.0, record_period_s=0.02)
    sel = res.t >= 50.0
    ee = equation_error_fit(res.t[sel], res.w_top[sel], res.w_bit[sel], res.tob[sel])
    model = build_model(cfg.string)
    w1 = modal_analysis(model, top_fixed=True)[0][0]
    assert math.sqrt(ee.k / ee.J) == pytest.approx(w1, rel=0.02)
    assert ee.k > 1.0 / np.sum(1.0 / model.stiffness) and ee.r2 > 0.99


@pytest.mark.slow
def test_without_drawings_the_identified_twin_replays_the_log(surface_bag: Path, tmp_path: Path) -> None:
    """No rig file at all (the issue's case: no geometry known): the log's operating point is written,
    a step that resolves the rig at the log's WOB, a warning that the packaged drive gains do not suit
    it, and the twin replayed along the logged top speed reproduces the log."""
    out = tmp_path / "bare.yaml"
    rc, text, err = run_cli("calibrate", "--stick-slip", str(surface_bag), "--stick-slip-window", "20:40",
                            "--bit-speed-unit", "rpm", "--law", "stribeck", "--bit-radius-m", "0.025",
                            "--identify-string", *SURFACE, "--top-torque-topic", "top_drive/torque", "--out", str(out))
    assert rc == 0, text + err
    assert "warning: the drive's speed loop" in text and "--string RIG.yaml" in text
    cfg = twin_config(load_params(out))
    assert cfg.wob_kn == pytest.approx(0.7, rel=0.01) and cfg.set_speed_rpm == pytest.approx(30.0, rel=0.02)
    assert 1e-5 <= cfg.dt_s <= 1e-3
    rc, text, err = run_cli("simulate", "--config", str(out), "--top-speed-from", str(surface_bag),
                            "--top-speed-unit", "rpm", "--log-window", "20:40", "--validate", "--json")
    assert rc == 0, err
    assert json.loads(text)["validation"]["verdict"] is True
