"""``drill-twin estimate --from BAG --out DIR``: a real bag in, a CSV and a real bag out, one-line errors."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from drill_twin.config import TABLE3, twin_config
from drill_twin.core.estimation import EnsembleEstimator, EstimatorConfig
from drill_twin.core.simulate import simulate
from drill_twin.io.bags import read_float_series, write_float_bag

EXE = [sys.executable, "-m", "drill_twin"]
T0_NS = 1_765_000_000_000_000_000  # wall-clock-like log times, as a recorder writes them


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*EXE, *args], capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    """30 s of the plant (rock x 0.8 against the nominal model): top drive at 100 Hz, DMM at 50 Hz."""
    cfg = replace(twin_config({"stochastic": True}), stochastic=replace(TABLE3, a0m=TABLE3.a0m * 0.8))
    tr = simulate(cfg, 30.0, start="spinup", seed=3)
    t_ns = T0_NS + np.arange(tr.t.size, dtype=np.int64) * 10_000_000
    bag = tmp_path_factory.mktemp("log") / "rig"
    write_float_bag(bag, {"top_drive/speed": (t_ns, tr.w_top), "top_drive/torque": (t_ns, tr.torque_top),
                          "dmm/bit_speed": (t_ns[::2], tr.w_bit[::2])})
    return bag, tr


def _reference(tr) -> np.ndarray:
    """The same estimator on the same samples (joining at 10 s, seed 4, 16 members), in this process."""
    cfg = replace(twin_config({"stochastic": True, "seed": 4}), stochastic=TABLE3)
    est = EnsembleEstimator(cfg, EstimatorConfig(members=16, seed=4), 0.01)
    ref = []
    for k in range(1001, tr.t.size):
        e = est.step(float(tr.torque_top[k]), float(tr.w_top[k]))
        if (k - 1000) % 2 == 0:
            ref.append((e.bit_speed_rad_s, e.bit_speed_std_rad_s, e.tob_nm, e.severity))
    return np.array(ref)


@pytest.mark.slow
def test_bunched_speed_stamps_pair_by_index(log, tmp_path):
    """A loaded lock-step recorder bunches a topic's stamps; the plant's torque has one sample more (its
    last state's). The i-th torque still goes with the i-th speed, timed by the steady torque stamps."""
    _, tr = log
    t_ns = T0_NS + np.arange(tr.t.size + 1, dtype=np.int64) * 10_000_000
    bunched = T0_NS + (np.arange(tr.t.size, dtype=np.int64) * 10_000_000) // 700_000_000 * 700_000_000
    bag = tmp_path / "bunched"
    write_float_bag(bag, {"top_drive/speed": (bunched, tr.w_top),
                          "top_drive/torque": (t_ns, np.append(tr.torque_top, tr.torque_top[-1]))})
    r = _run("estimate", "--from", str(bag), "--out", str(tmp_path / "est"), "--stochastic", "table3", "--start-s",
             "10", "--members", "16", "--seed", "4")
    assert r.returncode == 0, r.stderr
    a = np.loadtxt(tmp_path / "est" / "estimate.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(a[:, 0], 10.02 + 0.02 * np.arange(1000), atol=1e-9)
    np.testing.assert_allclose(a[:, 1:], _reference(tr), rtol=1e-8, atol=1e-6)


@pytest.mark.slow
def test_csv_and_bag_are_the_core_estimate(log, tmp_path):
    bag, tr = log
    out = tmp_path / "est"
    r = _run("estimate", "--from", str(bag), "--out", str(out), "--stochastic", "table3", "--start-s", "10",
             "--members", "16", "--seed", "4")
    assert r.returncode == 0, r.stderr
    assert "against the bag's dmm/bit_speed: RMS error" in r.stdout
    lines = (out / "estimate.csv").read_text().splitlines()
    assert lines[0] == "t_s,bit_speed_rad_s,bit_speed_std_rad_s,tob_nm,severity"
    a = np.loadtxt(out / "estimate.csv", delimiter=",", skiprows=1)
    assert a.shape == (1000, 5)  # 20 s at the DMM rate (50 Hz)
    np.testing.assert_allclose(a[:, 0], 10.02 + 0.02 * np.arange(1000), atol=1e-9)
    np.testing.assert_allclose(a[:, 1:], _reference(tr), rtol=1e-8, atol=1e-6)
    s = read_float_series(out / "estimate_bag", ["estimate/bit_speed", "estimate/bit_speed_std", "estimate/tob",
                                                 "estimate/severity"])
    for i, name in enumerate(("estimate/bit_speed", "estimate/bit_speed_std", "estimate/tob", "estimate/severity")):
        np.testing.assert_allclose(s[name].values, a[:, i + 1], rtol=1e-8, atol=1e-6)
        assert s[name].t_ns[0] == T0_NS + 1002 * 10_000_000  # the log's own times
    assert "warning: the estimate spans" in r.stderr  # 20 s is shorter than the 60 s severity window


@pytest.mark.parametrize(("args", "needle"), [
    (["--top-speed-topic", "rig/rpm"], "rig/rpm"),
    (["--start-s", "1000"], "--start-s 1000 s is beyond the log's end"),
    (["--members", "1"], "--members = 1 is outside [2, 4096]"),
    (["--stochastic", "NOFILE"], "stochastic parameters file not found"),
])
def test_user_mistakes_get_one_line(log, tmp_path, args, needle):
    bag, _ = log
    r = _run("estimate", "--from", str(bag), "--out", str(tmp_path / "e"), *args)
    assert r.returncode == 2, r.stdout
    assert needle in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


@pytest.mark.slow
def test_an_existing_estimate_is_not_overwritten(log, tmp_path):
    bag, _ = log
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "estimate.csv").write_text("keep\n")
    r = _run("estimate", "--from", str(bag), "--out", str(tmp_path / "e"))
    assert r.returncode == 2 and "not overwriting" in r.stderr
    assert (tmp_path / "e" / "estimate.csv").read_text() == "keep\n"


@pytest.mark.slow
def test_a_log_from_rest_starts_once_the_drive_runs(log, tmp_path):
    """The log starts with the string at rest: the filter (whose prior is a running twin) waits for the
    top drive to reach half the set speed, and says so; a drive that never turns is an error."""
    bag, tr = log
    r = _run("estimate", "--from", str(bag), "--out", str(tmp_path / "e"), "--members", "8", "--start-s", "0")
    assert r.returncode == 0, r.stderr
    k0 = int(np.argmax(np.abs(tr.w_top) >= 0.5 * 4 * np.pi))
    assert k0 > 0 and f"below half the set speed until {tr.t[k0]:.2f} s" in r.stderr
    r = _run("estimate", "--from", str(bag), "--out", str(tmp_path / "f"), "--rpm", "400")
    assert r.returncode == 2 and "never reaches half the model's set speed (400 rpm)" in r.stderr
