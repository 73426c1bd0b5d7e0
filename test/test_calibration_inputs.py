"""Calibration on logs with the properties of real rig logs, and the mistakes users make.

The logs are lab scale (N m, N, 1 kHz), their torque falls with speed from a peak at rest
(an exponential Stribeck law written here, independently of drill_twin's), the bit sticks
with slightly negative noisy speed, and the sensors are low-pass filtered. Each mistake
of the issue must end as a non-zero exit with a message naming the cause, or a
``warning:`` line: a law that cannot take the shape (a coefficient on its bound), a TOB
unit slip, opposite signs, a clockwise-negative log (must just work), a forgotten rpm
unit, time in the wrong unit, a "steady" window that is not steady, a short log; and the
CSV import's header mapping.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import butter, lfilter

from drill_twin import topics
from drill_twin.cli import main
from drill_twin.cli.calibrate import read_calibration
from drill_twin.config import load_params, twin_config
from drill_twin.io.bags import write_float_bag

RATE = 1000.0
R_BIT = 0.025
WOB = 700.0
OMEGA = math.pi  # 30 rpm
MU_S, MU_C, V_S = 0.30, 0.12, 2.0


def stribeck_nm(w: np.ndarray, wob: float = WOB) -> np.ndarray:
    """The test's own Stribeck law (not drill_twin's): Tb = Wob R [mu_c + (mu_s - mu_c) e^-|w|/v_s] sgn(w)."""
    return wob * R_BIT * (MU_C + (MU_S - MU_C) * np.exp(-np.abs(w) / V_S)) * np.sign(w)


def lab_stick_slip(seed: int = 1, duration_s: float = 12.0, stuck: float = 0.25) -> dict[str, np.ndarray]:
    """A stick-slip sweep: stuck a fraction ``stuck`` of each 0.5 s cycle (torque winding up below
    the static limit, speed 0 + noise, so slightly negative at times), then a slip peak."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * RATE)
    t = np.arange(n) / RATE
    ph = (t / 0.5) % 1.0
    slip = ph > stuck
    peak = 2.6 * OMEGA * 0.75 / (1.0 - stuck)  # the same mean speed whatever the stuck fraction
    w = np.where(slip, peak * np.abs(np.sin(np.pi * (ph - stuck) / (1.0 - stuck))) ** 1.2, 0.0)
    tob = np.where(slip, stribeck_nm(np.maximum(w, 1e-9)), WOB * R_BIT * MU_S * ph / stuck * 0.98)
    b, a = butter(2, 40.0, fs=RATE)
    w = lfilter(b, a, w) + 0.01 * rng.standard_normal(n)
    tob = lfilter(b, a, tob) + 0.01 * rng.standard_normal(n)
    return {"t": t, "w": w, "tob": tob, "wob": WOB + 3.0 * rng.standard_normal(n)}


def bag(tmp: Path, name: str, a: dict[str, np.ndarray], w_scale: float = 1.0, tob_scale: float = 1.0,
        t_scale: float = 1.0) -> Path:
    t = np.round(a["t"] * t_scale * 1e9).astype(np.int64)
    return write_float_bag(tmp / name, {topics.BIT_SPEED: (t, a["w"] * w_scale), topics.TOB: (t, a["tob"] * tob_scale),
                                        topics.WOB: (t, a["wob"])})


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("lab")
    a = lab_stick_slip()
    return {"ok": bag(d, "ok", a), "cw": bag(d, "cw", a, -1.0, -1.0), "tobneg": bag(d, "tobneg", a, 1.0, -1.0),
            # a log in rpm of a rig at 60 rpm (the sweep's speeds doubled), read as rad/s: 573 rpm "nominal"
            "rpm": bag(d, "rpm", a, 2 * 30 / math.pi), "short": bag(d, "short", lab_stick_slip(duration_s=3.0))}


def run(capsys: pytest.CaptureFixture[str], out: Path, *argv: str) -> tuple[int, str, str]:
    rc = main(["calibrate", *argv, "--out", str(out)])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def one_error(rc: int, err: str, out: Path) -> str:
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
    assert not out.exists()
    return lines[0]


@pytest.mark.slow
def test_eq5_on_a_static_friction_log_fails_naming_bound_and_law(lab: dict, tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c.yaml"
    rc, _o, err = run(capsys, out, "--stick-slip", str(lab["ok"]), "--law", "eq5")
    msg = one_error(rc, err, out)
    assert "bound" in msg and "law" in msg and "--law auto" in msg
    assert any(f"{k} = " in msg for k in ("a0", "a1", "a2", "a3")), msg
    # --accept writes it anyway, with warning lines
    rc, text, _e = run(capsys, out, "--stick-slip", str(lab["ok"]), "--law", "eq5", "--accept")
    assert rc == 0 and out.exists()
    assert any(ln.startswith("warning: eq5: ") and "bound" in ln for ln in text.splitlines()), text
    assert read_calibration(out)["calibration.accepted_with_problems"] is True


def test_auto_keeps_a_static_friction_law_and_the_file_runs(lab: dict, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c.yaml"
    rc, text, err = run(capsys, out, "--stick-slip", str(lab["ok"]), "--law", "auto", "--bit-radius-m", str(R_BIT),
                        "--string", "config/rig_lab.yaml")
    assert rc == 0, err
    p = read_calibration(out)
    assert p["bitrock_law"] in ("stribeck", "linear") and p["calibration.law_selection"] == "auto (BIC)"
    bics = {k: p[f"calibration.compare.{k}.bic"] for k in ("eq5", "stribeck", "linear")}
    assert min(bics, key=bics.get) == p["bitrock_law"]  # kept by the criterion
    assert "bit-rock laws compared" in text and text.count("AIC") >= 3
    if p["bitrock_law"] == "stribeck":
        # the sensor low-pass smears the fast slip phase: measured mu_s -2 %, mu_c -15 % on this sweep
        assert p["mu_s"] == pytest.approx(MU_S, rel=0.10) and p["mu_c"] == pytest.approx(MU_C, rel=0.25)
    assert p["stochastic"] is False  # no steady log: deterministic only, said so
    assert "no steady log" in text
    # lab scale prints as N and N m, never as 0.0007 kN
    assert "WOB 70" in text and " N m" in text and "kN" not in text
    cfg = twin_config(load_params(out))  # the loaders accept it: the user's rig, the fitted law
    assert cfg.bitrock.law == p["bitrock_law"] and cfg.string.bit_radius_m == R_BIT
    assert cfg.string.ir_kg_m2 == 1.2 and cfg.wob_kn == pytest.approx(0.7)


def test_tob_unit_slip_names_the_bound_and_the_unit(lab: dict, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c.yaml"
    rc, _o, err = run(capsys, out, "--stick-slip", str(lab["ok"]), "--law", "stribeck", "--tob-unit", "kN.m",
                      "--bit-radius-m", str(R_BIT))
    msg = one_error(rc, err, out)
    assert "mu_s" in msg and "upper bound" in msg and "unit" in msg and "--tob-unit" in msg


def test_opposite_signs_are_an_error_that_says_sign(lab: dict, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c.yaml"
    rc, _o, err = run(capsys, out, "--stick-slip", str(lab["tobneg"]), "--law", "stribeck", "--bit-radius-m", "0.025")
    msg = one_error(rc, err, out)
    assert "sign" in msg and "--tob-sign -1" in msg
    # and --tob-sign -1 fixes it
    rc, _o, err = run(capsys, out, "--stick-slip", str(lab["tobneg"]), "--law", "stribeck", "--bit-radius-m", "0.025",
                      "--tob-sign", "-1")
    assert rc == 0, err


def test_clockwise_negative_log_gives_the_same_calibration(lab: dict, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    argv = ("--law", "stribeck", "--bit-radius-m", "0.025")
    rc, _t, err = run(capsys, tmp_path / "a.yaml", "--stick-slip", str(lab["ok"]), *argv)
    assert rc == 0, err
    rc, text, err = run(capsys, tmp_path / "b.yaml", "--stick-slip", str(lab["cw"]), *argv)
    assert rc == 0, err
    assert "clockwise-negative" in text and "flipped" in text
    a, b = read_calibration(tmp_path / "a.yaml"), read_calibration(tmp_path / "b.yaml")
    for k in ("mu_s", "mu_c", "v_s_rad_s", "viscous_s_rad"):
        assert b[k] == pytest.approx(a[k], rel=1e-6), k  # the optimiser's precision, not the CPU's last digits
    assert b["calibration.sign_stick_slip"] == -1.0
    # an explicit --sign +1 on the clockwise log refuses, naming the sign
    rc, _o, err = run(capsys, tmp_path / "c.yaml", "--stick-slip", str(lab["cw"]), *argv, "--sign", "+1")
    assert "sign" in one_error(rc, err, tmp_path / "c.yaml")


def test_a_bit_stuck_most_of_the_time_is_not_flipped(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Stuck 60 % of the time: the median speed is the stuck bit's noise around 0 (here
    negative); auto must not take that for a clockwise-negative log."""
    a = lab_stick_slip(stuck=0.6)
    a["w"] = a["w"] - 0.02  # the stuck bit reads slightly negative
    assert np.median(a["w"]) < 0 < np.mean(a["w"])
    rc, text, err = run(capsys, tmp_path / "c.yaml", "--stick-slip", str(bag(tmp_path, "stuck", a)), "--law",
                        "stribeck", "--bit-radius-m", "0.025", "--accept")
    assert rc == 0, err
    assert "clockwise-negative" not in text and read_calibration(tmp_path / "c.yaml")["calibration.sign_stick_slip"] == 1.0


def test_forgotten_rpm_unit_warns_about_the_nominal_speed(lab: dict, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c.yaml"
    rc, text, err = run(capsys, out, "--stick-slip", str(lab["rpm"]), "--law", "stribeck", "--bit-radius-m", "0.025",
                        "--accept")
    allout = text + err
    assert "outside 1-400 rpm" in allout and "--bit-speed-unit" in allout
    rc, text, err = run(capsys, tmp_path / "d.yaml", "--stick-slip", str(lab["rpm"]), "--law", "stribeck",
                        "--bit-radius-m", "0.025", "--bit-speed-unit", "rpm")
    assert rc == 0 and "outside 1-400 rpm" not in text


def test_short_log_warns(lab: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, text, err = run(capsys, tmp_path / "c.yaml", "--stick-slip", str(lab["short"]), "--law", "stribeck",
                        "--bit-radius-m", "0.025", "--accept")
    assert rc == 0, err
    assert any(ln.startswith("warning:") and "only 3" in ln and "s of log" in ln for ln in text.splitlines()), text


def test_time_unit_slips(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = lab_stick_slip(duration_s=10.0)
    # ms written, read as us: 10 000 samples in 10 ms = 1 MHz: refused, naming the time unit
    p = bag(tmp_path, "fast", a, t_scale=1e-3)
    rc, _o, err = run(capsys, tmp_path / "c.yaml", "--stick-slip", str(p), "--bit-radius-m", "0.025")
    msg = one_error(rc, err, tmp_path / "c.yaml")
    assert "time unit" in msg and "Hz" in msg
    # all stamps equal ("0.0 s"): refused
    a0 = dict(a, t=np.zeros_like(a["t"]))
    rc, _o, err = run(capsys, tmp_path / "d.yaml", "--stick-slip", str(bag(tmp_path, "zero", a0)),
                      "--bit-radius-m", "0.025")
    msg = one_error(rc, err, tmp_path / "d.yaml")
    assert "0.0 s" in msg or "equal" in msg
    # ms read as s: 1 Hz over 10 000 s, a warning that names --time-unit ms
    rc, text, err = run(capsys, tmp_path / "e.yaml", "--stick-slip", str(bag(tmp_path, "slow", a, t_scale=1e3)),
                        "--law", "stribeck", "--bit-radius-m", "0.025", "--accept")
    assert "--time-unit ms" in text + err and "warning:" in text + err


def test_steady_window_that_is_not_steady_warns(lab: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(3)
    n = 15_000
    t = np.arange(n) / RATE
    w = OMEGA * (1.0 + 0.4 * np.sin(2 * np.pi * 1.5 * t)) + 0.01 * rng.standard_normal(n)  # severity ~0.4, no sticking
    steady = {"t": t, "w": w, "tob": stribeck_nm(w, 400.0) * (1 + 0.02 * rng.standard_normal(n)),
              "wob": np.full(n, 400.0)}
    p = bag(tmp_path, "wavy", steady)
    rc, text, err = run(capsys, tmp_path / "c.yaml", "--stick-slip", str(lab["ok"]), "--steady", str(p),
                        "--law", "stribeck", "--bit-radius-m", "0.025", "--rpm", "30")
    assert rc == 0, err
    assert any(ln.startswith("warning:") and "not steady rotation" in ln for ln in text.splitlines()), text


def test_windows_select_the_segments_of_one_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ss = lab_stick_slip(duration_s=10.0)
    rng = np.random.default_rng(4)
    n = 10_000
    w = OMEGA + 0.02 * rng.standard_normal(n)
    st = {"t": np.arange(n) / RATE + 10.0, "w": w, "tob": stribeck_nm(w, 300.0) * (1 + 0.03 * rng.standard_normal(n)),
          "wob": np.full(n, 300.0)}
    both = {k: np.concatenate([ss[k], st[k]]) for k in ss}  # 0-10 s stick-slip at 700 N, 10-20 s steady at 300 N
    p = bag(tmp_path, "both", both)
    out = tmp_path / "c.yaml"
    rc, text, err = run(capsys, out, "--stick-slip", str(p), "--stick-slip-window", "1:10", "--steady-window", "11:20",
                        "--law", "stribeck", "--bit-radius-m", "0.025", "--rpm", "30")
    assert rc == 0, err
    c = read_calibration(out)
    assert c["calibration.stick_slip_window_s"] == "1:10" and c["calibration.steady_window_s"].startswith("11:")
    assert c["calibration.wob_kn_stick_slip"] == pytest.approx(0.7, rel=0.01)
    assert c["calibration.wob_kn_steady"] == pytest.approx(0.3, rel=0.01)
    assert c["stochastic"] is True and c["calibration.samples_steady"] == 9000
    # a window past the end of the log
    rc, _o, err = run(capsys, tmp_path / "d.yaml", "--stick-slip", str(p), "--stick-slip-window", "30:40")
    assert "starts after the log ends" in one_error(rc, err, tmp_path / "d.yaml")
    rc, _o, err = run(capsys, tmp_path / "d.yaml", "--stick-slip", str(p), "--stick-slip-window", "5")
    assert "START:END" in one_error(rc, err, tmp_path / "d.yaml")


# --------------------------------------------------------------------------- bag import mapping
def test_bag_import_sanitises_renames_and_prints(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from drill_twin.io.bags import read_float_series

    csv = tmp_path / "daq.csv"
    csv.write_text("Time [ms],Bit Speed [rpm],Torque on Bit [N m],WOB [N]\n0,30,1.5,700\n1,31,1.6,701\n2,29,1.4,699\n")
    rc = main(["bag", "import", str(csv), "--out", str(tmp_path / "b"), "--time-unit", "ms",
               "--rename", "Bit Speed [rpm]=dmm/bit_speed", "--rename", "wob_n=dmm/wob"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "'Bit Speed [rpm]' -> topic dmm/bit_speed (renamed)" in text
    assert "'Torque on Bit [N m]' -> topic torque_on_bit_n_m (sanitised)" in text
    assert "'WOB [N]' -> topic dmm/wob (renamed)" in text  # a rename may name the sanitised form
    s = read_float_series(tmp_path / "b", ["dmm/bit_speed", "torque_on_bit_n_m", "dmm/wob"])
    np.testing.assert_array_equal(s["dmm/bit_speed"].values, [30, 31, 29])
    np.testing.assert_array_equal(s["dmm/bit_speed"].t_ns, [0, 1_000_000, 2_000_000])


@pytest.mark.parametrize("header, args, pattern", [
    ("t,rpm,tob,rpm", [], r"'rpm' appear more than once"),
    ("t,Bit Speed,bit_speed", [], r"columns 'Bit Speed' and 'bit_speed' both become topic 'bit_speed'"),
    ("t,a,b", ["--rename", "c=x"], r"--rename c=x: no column 'c'"),
    ("t,a,b", ["--rename", "a=bad name"], r"not a valid ROS topic name"),
    ("t,a,b", ["--rename", "a"], r"give OLD=NEW"),
    ("t,[%],b", [], r"gives no ROS topic name"),
], ids=["duplicate", "collision", "rename-missing", "rename-bad", "rename-syntax", "unusable"])
def test_bag_import_mapping_errors(header: str, args: list[str], pattern: str, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    import re

    csv = tmp_path / "daq.csv"
    csv.write_text(header + "\n" + ",".join(["1"] * len(header.split(","))) + "\n")
    rc = main(["bag", "import", str(csv), "--out", str(tmp_path / "b"), *args])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and re.search(pattern, err), err
    assert not (tmp_path / "b").exists()


def test_bag_import_warns_on_a_time_unit_slip(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "daq.csv"
    csv.write_text("time,rpm\n" + "".join(f"{i},30\n" for i in range(50)))  # ms, unstated
    assert main(["bag", "import", str(csv), "--out", str(tmp_path / "b")]) == 0  # ms read as s
    text = capsys.readouterr().out
    assert "warning:" in text and "--time-unit ms" in text and "1 Hz" in text


@pytest.mark.slow
def test_residual_above_max_rms_is_refused(lab: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c.yaml"
    rc, _o, err = run(capsys, out, "--stick-slip", str(lab["ok"]), "--law", "linear", "--bit-radius-m", "0.025",
                      "--max-rms", "0.5")
    msg = one_error(rc, err, out)
    assert "relative RMS residual" in msg and "above --max-rms 0.5 %" in msg and "law" in msg


def test_wob_unit_slip_names_the_unit_and_the_implausible_level(lab: dict, tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    # a log in N read as kN: the friction level comes out 1000x too small
    out = tmp_path / "c.yaml"
    rc, _o, err = run(capsys, out, "--stick-slip", str(lab["ok"]), "--law", "stribeck", "--bit-radius-m", "0.025",
                      "--wob-unit", "kN")
    msg = one_error(rc, err, out)
    assert "bound" in msg and "unit" in msg and "--wob-unit" in msg and "outside 0.01-2" in msg
