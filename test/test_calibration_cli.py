"""``drill-twin calibrate`` on real bag files: formats, units and topic options, bad input.

The logs here are small synthetic arrays with a known answer (a stick-slip sweep on the
Table 2 curve, an exact OU process for the steady log) written by the real writers
(rosbags for rosbag2 and ROS 1, mcap for bare .mcap). Every bad input must end as exactly
one ``error: ...`` line on stderr, exit code 2, and no output file (an existing one
untouched).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drill_twin import topics
from drill_twin.cli import main
from drill_twin.cli.calibrate import read_calibration
from drill_twin.config import TABLE3, BitRockParams, load_params, load_stochastic, twin_config
from drill_twin.core.bitrock import friction_shape
from drill_twin.io.bags import write_float_bag, write_float_bag1, write_float_mcap

TABLE2 = BitRockParams()
R_BIT = 0.108
OMEGA = 4.0 * math.pi
N = 3000  # 60 s at 50 Hz
DT_NS = 20_000_000


def _stick_slip_arrays(rng: np.random.Generator) -> dict[str, np.ndarray]:
    t = np.arange(N) * 0.02
    w = OMEGA * np.clip(1.0 - 1.3 * np.cos(2 * np.pi * t / 8.0), 0.0, None)
    tob = 245e3 * R_BIT * TABLE2.a0 * friction_shape(w, TABLE2) + 10 * rng.standard_normal(N)
    return {"w": w + 0.01 * rng.standard_normal(N), "tob": tob, "wob": np.full(N, 245e3)}


def _steady_arrays(rng: np.random.Generator) -> dict[str, np.ndarray]:
    k1, k2, dt = TABLE3.nu1 * OMEGA**2, TABLE3.nu2 * OMEGA, 0.02
    b = math.exp(-k1 * dt)
    var = k2**2 / (2 * k1)
    xi = rng.standard_normal(N)
    H = np.empty(N)
    H[0] = math.sqrt(var) * xi[0]
    for i in range(1, N):
        H[i] = b * H[i - 1] + math.sqrt(var * (1 - b * b)) * xi[i]
    w = np.full(N, OMEGA) + 0.01 * rng.standard_normal(N)
    tob = 191e3 * R_BIT * TABLE3.a0m * (TABLE3.h + H) ** 2 * friction_shape(w, TABLE2)
    return {"w": w, "tob": tob, "wob": np.full(N, 191e3)}


def _series(a: dict[str, np.ndarray], names: tuple[str, str, str | None] = (topics.BIT_SPEED, topics.TOB, topics.WOB),
            scale: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    t = np.arange(N, dtype=np.int64) * DT_NS
    out = {names[0]: (t, a["w"] * scale[0]), names[1]: (t, a["tob"] * scale[1])}
    if names[2]:
        out[names[2]] = (t, a["wob"] * scale[2])
    return out


@pytest.fixture(scope="module")
def arrays() -> dict[str, dict[str, np.ndarray]]:
    rng = np.random.default_rng(42)
    return {"ss": _stick_slip_arrays(rng), "st": _steady_arrays(rng)}


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory, arrays: dict) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("cal_good")
    return {"ss": write_float_bag(d / "ss", _series(arrays["ss"])), "st": write_float_bag(d / "st", _series(arrays["st"]))}


@pytest.fixture(scope="module")
def reference_file(good: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cal_ref") / "ref.yaml"
    assert main(["calibrate", "--stick-slip", str(good["ss"]), "--steady", str(good["st"]), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def reference(reference_file: Path) -> dict:
    return read_calibration(reference_file)


def calibrate_ok(capsys: pytest.CaptureFixture[str], out: Path, *argv: str) -> dict:
    rc = main(["calibrate", *argv, "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    return read_calibration(out)


def calibrate_fails(capsys: pytest.CaptureFixture[str], out: Path, *argv: str) -> str:
    rc = main(["calibrate", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert not out.exists()
    assert not list(out.parent.glob(f".{out.name}*")), "a temporary file was left behind"
    return lines[0]


REAL = ("a0", "a1", "a2", "a3", "nu1", "nu2", "a0m")


# --------------------------------------------------------------------------- good input
@pytest.mark.slow
def test_recovers_known_parameters_and_file_loads_everywhere(reference: dict, reference_file: Path) -> None:
    # a near noise-free sweep: what is left is the bias of averaging over 0.27 rad/s wide
    # intervals where the curve bends hardest (peak at 1/sqrt(a3) = 0.49 rad/s). It moves the
    # correlated pair a2/a3 by up to ~7 % while the curve itself stays within 1 % above 1 rad/s.
    fit = BitRockParams(*(reference[k] for k in ("a0", "a1", "a2", "a3")))
    w = np.linspace(1.0, 25.0, 200)
    curve_err = fit.a0 * friction_shape(w, fit) / (TABLE2.a0 * friction_shape(w, TABLE2)) - 1
    assert np.max(np.abs(curve_err)) < 0.01
    assert reference["a0"] == pytest.approx(TABLE2.a0, rel=0.01)
    for k in ("a1", "a2", "a3"):
        assert reference[k] == pytest.approx(getattr(TABLE2, k), rel=0.10), k
    # 60 s of exact OU: 4 sigma of the MLE's asymptotic std (nu1 ~4.7 %, nu2 ~2.1 % at 1 sigma)
    assert abs(reference["nu1"] - TABLE3.nu1) < 4 * reference["calibration.nu1_std"]
    assert abs(reference["nu2"] - TABLE3.nu2) < 4 * reference["calibration.nu2_std"]
    assert reference["a0m"] == pytest.approx(TABLE3.a0m, rel=0.01)
    assert reference["stochastic"] is True
    assert reference["calibration.iterations"] == 2
    assert reference["calibration.wob_kn_stick_slip"] == pytest.approx(245.0)
    cfg = twin_config(load_params(reference_file))  # as the CLIs load it: the metadata section is not read
    assert cfg.bitrock.a2 == pytest.approx(reference["a2"])
    assert cfg.stochastic is not None and cfg.stochastic.nu2 == pytest.approx(reference["nu2"])
    assert cfg.wob_kn == 245.0 and cfg.set_speed_rpm == 120.0  # the twin's defaults, not the data's
    assert cfg.stochastic.a0m == pytest.approx(reference["a0m"])


@pytest.mark.slow
def test_stochastic_file_option_reads_output(reference: dict, good: dict, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c.yaml"
    calibrate_ok(capsys, out, "--stick-slip", str(good["ss"]), "--steady", str(good["st"]))
    sp = load_stochastic(out)  # `--stochastic FILE` of the other CLIs
    assert sp.nu1 == pytest.approx(reference["nu1"])


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["sqlite3", "mcap-file", "ros1", "float32"])
def test_every_format_gives_the_same_result(fmt: str, arrays: dict, reference: dict, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    paths = {}
    for k in ("ss", "st"):
        s = _series(arrays[k])
        if fmt == "sqlite3":
            paths[k] = write_float_bag(tmp_path / k, s, storage="sqlite3")
        elif fmt == "mcap-file":
            paths[k] = write_float_mcap(tmp_path / f"{k}.mcap", s)
        elif fmt == "ros1":
            paths[k] = write_float_bag1(tmp_path / f"{k}.bag", s)
        else:
            paths[k] = write_float_bag(tmp_path / k, s, msgtype="std_msgs/msg/Float32")
    got = calibrate_ok(capsys, tmp_path / "c.yaml", "--stick-slip", str(paths["ss"]), "--steady", str(paths["st"]))
    rel = 1e-5 if fmt == "float32" else 1e-12  # float32 rounds each sample to ~6e-8
    for k in REAL:
        assert got[k] == pytest.approx(reference[k], rel=rel), k


# Calibrations of the same samples in other units or from other inputs are compared at the
# optimiser's own precision: the last digits of a fit depend on the CPU's and BLAS's rounding
# (3e-9 between an AVX-512 and an AVX2 machine), never 1e-9 (docs/testing.md, "Tolerances").
OPT_REL = 1e-6


def test_units_and_topic_names_options(arrays: dict, reference: dict, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    names = ("/rig7/downhole/rpm", "/rig7/downhole/torque", "/rig7/surface/wob")
    scale = (30.0 / math.pi, 1e-3, 1e-3)  # rpm, kN.m, kN
    p = {k: write_float_bag(tmp_path / k, _series(arrays[k], names, scale)) for k in ("ss", "st")}
    got = calibrate_ok(capsys, tmp_path / "c.yaml", "--stick-slip", str(p["ss"]), "--steady", str(p["st"]),
                       "--bit-speed-topic", "downhole/rpm", "--tob-topic", "/rig7/downhole/torque",
                       "--wob-topic", "surface/wob", "--bit-speed-unit", "rpm", "--tob-unit", "kN.m", "--wob-unit", "kN")
    for k in REAL:
        assert got[k] == pytest.approx(reference[k], rel=OPT_REL), k


def test_wob_kn_when_wob_not_logged(arrays: dict, reference: dict, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    p = {k: write_float_bag(tmp_path / k, _series(arrays[k], (topics.BIT_SPEED, topics.TOB, None))) for k in ("ss", "st")}
    base = ("--stick-slip", str(p["ss"]), "--steady", str(p["st"]))
    msg = calibrate_fails(capsys, tmp_path / "c.yaml", *base)
    assert "dmm/wob" in msg and "--wob-kn" in msg and "/dmm/tob" in msg  # says what is there
    got = calibrate_ok(capsys, tmp_path / "c.yaml", *base, "--wob-kn", "245", "191")
    for k in REAL:
        assert got[k] == pytest.approx(reference[k], rel=OPT_REL), k
    assert got["calibration.wob_kn_steady"] == 191.0
    # one value for both logs: a0m then scales with the wrong steady WOB (245 instead of 191)
    one = calibrate_ok(capsys, tmp_path / "d.yaml", *base, "--wob-kn", "245")
    assert one["a0m"] == pytest.approx(reference["a0m"] * 191 / 245, rel=OPT_REL)


def test_nominal_rpm_option(good: dict, reference: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    got = calibrate_ok(capsys, tmp_path / "c.yaml", "--stick-slip", str(good["ss"]), "--steady", str(good["st"]),
                       "--rpm", "240")  # nu1 = kappa1 / Omega^2, nu2 = kappa2 / Omega
    assert got["nu1"] == pytest.approx(reference["nu1"] * reference["calibration.rpm"] ** 2 / 240**2, rel=OPT_REL)
    assert got["nu2"] == pytest.approx(reference["nu2"] * reference["calibration.rpm"] / 240, rel=OPT_REL)


@pytest.mark.slow
def test_report_and_validate(good: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, rep = tmp_path / "c.yaml", tmp_path / "report"
    rc = main(["calibrate", "--stick-slip", str(good["ss"]), "--steady", str(good["st"]), "--out", str(out),
               "--report", str(rep), "--validate", "--validate-duration", "20", "--validate-runs", "2"])
    text = capsys.readouterr().out
    assert rc == 0
    assert {p.name for p in rep.iterdir()} == {"tob_vs_bit_speed.png", "process.png", "psd_bit_speed.png", "summary.txt",
                                               "bitrock_fit.csv", "bitrock_residuals.png", "acf.png"}
    fit_csv = np.genfromtxt(rep / "bitrock_fit.csv", delimiter=",", names=True)
    assert fit_csv.dtype.names[:3] == ("bit_speed_rad_s", "tob_log_nm", "tob_model_nm")
    assert fit_csv.size == 99  # the 100 intervals less the first
    # the model column is the fitted law on the intervals: close to the log's means (a near noise-free sweep)
    rel = np.abs(fit_csv["tob_model_nm"] - fit_csv["tob_log_nm"]) / np.mean(fit_csv["tob_log_nm"])
    assert np.sqrt(np.mean(rel**2)) < 0.01
    for p in rep.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    summary = (rep / "summary.txt").read_text()
    assert "nu1 =" in summary and "validation" in summary
    # the validation table: the steady log's own severity next to the twin's
    rows = [ln for ln in text.splitlines() if ln.startswith("  bit speed std [rpm]")]
    assert "severity [-]" in text and len(rows) == 2  # one row per log


# --------------------------------------------------------------------------- bad input
def test_missing_file(good: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    msg = calibrate_fails(capsys, tmp_path / "c.yaml", "--stick-slip", str(tmp_path / "nope"), "--steady", str(good["st"]))
    assert "not found" in msg and "nope" in msg


def test_not_a_bag(good: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    junk = tmp_path / "notes.mcap"
    junk.write_text("this is not a bag\n" * 10)
    msg = calibrate_fails(capsys, tmp_path / "c.yaml", "--stick-slip", str(junk), "--steady", str(good["st"]))
    assert "notes.mcap" in msg


def test_empty_bag(good: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    empty = write_float_bag(tmp_path / "empty", {topics.BIT_SPEED: (np.zeros(0, np.int64), np.zeros(0))})
    msg = calibrate_fails(capsys, tmp_path / "c.yaml", "--stick-slip", str(good["ss"]), "--steady", str(empty))
    assert "empty" in msg


def test_topic_absent_lists_what_is_there(good: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    msg = calibrate_fails(capsys, tmp_path / "c.yaml", "--stick-slip", str(good["ss"]), "--steady", str(good["st"]),
                          "--tob-topic", "dmm/torque")
    assert "dmm/torque" in msg and "/dmm/tob" in msg and "/dmm/bit_speed" in msg


def test_wrong_type(good: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    String = store.types["std_msgs/msg/String"]
    path = tmp_path / "strings"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/dmm/bit_speed", "std_msgs/msg/String", typestore=store)
        c2 = w.add_connection("/dmm/tob", "std_msgs/msg/String", typestore=store)
        for i in range(10):
            w.write(c, i * DT_NS, store.serialize_cdr(String(data="12.5"), "std_msgs/msg/String"))
            w.write(c2, i * DT_NS, store.serialize_cdr(String(data="5000"), "std_msgs/msg/String"))
    msg = calibrate_fails(capsys, tmp_path / "c.yaml", "--stick-slip", str(path), "--steady", str(good["st"]),
                          "--wob-kn", "245")
    assert "std_msgs/msg/String" in msg


def test_too_few_samples(arrays: dict, good: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    short = {k: (t[:200], v[:200]) for k, (t, v) in _series(arrays["st"]).items()}
    p = write_float_bag(tmp_path / "short", short)
    msg = calibrate_fails(capsys, tmp_path / "c.yaml", "--stick-slip", str(good["ss"]), "--steady", str(p))
    assert "too few" in msg and "200" in msg


def test_nan_refused_or_skipped(arrays: dict, good: dict, reference: dict, tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    s = _series(arrays["st"])
    t, tob = s[topics.TOB]
    tob = tob.copy()
    tob[[100, 101, 2000]] = [np.nan, np.inf, np.nan]
    s[topics.TOB] = (t, tob)
    p = write_float_bag(tmp_path / "nan", s)
    argv = ("--stick-slip", str(good["ss"]), "--steady", str(p))
    msg = calibrate_fails(capsys, tmp_path / "c.yaml", *argv)
    assert "3 NaN/inf samples" in msg and "--nan skip" in msg
    got = calibrate_ok(capsys, tmp_path / "c.yaml", *argv, "--nan", "skip")
    assert got["calibration.dropped_steady"] == 3
    assert got["nu1"] == pytest.approx(reference["nu1"], rel=0.02)  # 3 of 3000 samples gone


def test_time_going_backwards(arrays: dict, good: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    F = store.types["std_msgs/msg/Float64"]
    t = np.arange(N, dtype=np.int64) * DT_NS
    t[1500:1510] -= 5 * 10**9  # a clock step back by 5 s
    path = tmp_path / "backwards"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = [w.add_connection(n, "std_msgs/msg/Float64", typestore=store) for n in (topics.BIT_SPEED, topics.TOB)]
        a = arrays["st"]
        for i in range(N):  # written in this order, as a recorder would have
            w.write(conns[0], int(t[i]), store.serialize_cdr(F(data=float(a["w"][i])), "std_msgs/msg/Float64"))
            w.write(conns[1], int(t[i]), store.serialize_cdr(F(data=float(a["tob"][i])), "std_msgs/msg/Float64"))
    msg = calibrate_fails(capsys, tmp_path / "c.yaml", "--stick-slip", str(good["ss"]), "--steady", str(path),
                          "--wob-kn", "191")
    assert "time goes backwards" in msg and "sample 1500" in msg


def test_no_stick_slip_in_stick_slip_log(good: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    msg = calibrate_fails(capsys, tmp_path / "c.yaml", "--stick-slip", str(good["st"]), "--steady", str(good["st"]))
    assert "no stick-slip in the stick-slip log" in msg


def test_steady_log_with_stick_slip(good: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    msg = calibrate_fails(capsys, tmp_path / "c.yaml", "--stick-slip", str(good["ss"]), "--steady", str(good["ss"]),
                          "--rpm", "120")
    assert "steady log shows stick-slip" in msg


@pytest.mark.parametrize("opt, match", [(("--max-iterations", "1"), "did not converge in 1 iteration")])
def test_fit_not_converging(opt: tuple[str, str], match: str, good: dict, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    msg = calibrate_fails(capsys, tmp_path / "c.yaml", "--stick-slip", str(good["ss"]), "--steady", str(good["st"]), *opt)
    assert match in msg


def test_failure_leaves_existing_output_untouched(good: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c.yaml"
    out.write_text("old: 1\n")
    rc = main(["calibrate", "--stick-slip", str(good["st"]), "--steady", str(good["st"]), "--out", str(out)])
    assert rc == 2 and out.read_text() == "old: 1\n"
    assert len(list(tmp_path.iterdir())) == 1
    capsys.readouterr()


@pytest.mark.parametrize("argv, match", [
    (("--rpm", "-5"), "--rpm"), (("--wob-kn", "1", "2", "3"), "--wob-kn"), (("--skip-s", "-1"), "--skip-s"),
    (("--bit-speed-unit", "deg/s"), "invalid choice"), (("--sample-rate-hz", "0"), "--sample-rate-hz"),
    (("--report", __file__), "not a directory"), (("--min-samples", "50"), "--min-samples: must be >= 100"),
    (("--max-rms", "0"), "--max-rms"), (("--validate-runs", "1.5"), "not an integer"),
    (("--identify-lowpass-hz", "-1"), "--identify-lowpass-hz"), (("--skip-s", "nan"), "--skip-s")])
def test_bad_options(argv: tuple[str, ...], match: str, good: dict, tmp_path: Path,
                     capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c.yaml"
    try:
        rc = main(["calibrate", "--stick-slip", str(good["ss"]), "--steady", str(good["st"]), "--out", str(out), *argv])
    except SystemExit as e:  # argparse errors: one line, exit 2
        rc = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: ") and match in err[0]
    assert not out.exists()


def test_console_script_one_line_error(tmp_path: Path) -> None:
    """The real console entry point, in its own process: exit 2, one line, no traceback."""
    exe = Path(sys.executable).with_name("drill-twin")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "drill_twin"]
    p = subprocess.run(cmd + ["calibrate", "--stick-slip", str(tmp_path / "a"), "--steady", str(tmp_path / "b"),
                              "--out", str(tmp_path / "c.yaml")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0 and p.stderr.startswith("error: ") and "Traceback" not in p.stderr
    assert not (tmp_path / "c.yaml").exists()


@pytest.mark.ros
def test_plant_node_loads_the_calibrated_file(good: dict, tmp_path: Path, ros_env: dict[str, str],
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """A real plant_node process with ``--params-file calibrated.yaml``: its live parameters
    (asked over DDS) are the file's, the calibration.* metadata is ignored, and the data's
    WOB does not replace the node's."""
    import rclpy
    from rcl_interfaces.srv import GetParameters

    out = tmp_path / "calibrated.yaml"
    p = calibrate_ok(capsys, out, "--stick-slip", str(good["ss"]), "--steady", str(good["st"]), "--wob-kn", "300", "191")
    proc = subprocess.Popen([sys.executable, "-m", "drill_twin.ros.plant_node", "--ros-args", "--params-file", str(out),
                             "-p", "mode:=realtime"], env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("calibration_probe", context=ctx)
        client = node.create_client(GetParameters, "/plant_node/get_parameters")
        assert client.wait_for_service(timeout_sec=30.0), "plant_node did not come up"
        names = ["stochastic", *REAL, "wob_kn"]
        fut = client.call_async(GetParameters.Request(names=names))
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        executor.spin_until_future_complete(fut, timeout_sec=10.0)
        values = fut.result().values
        assert values[0].bool_value is True
        for name, v in zip(REAL, values[1:]):
            assert v.double_value == pytest.approx(p[name], rel=1e-12), name
        assert values[-1].double_value == 245.0  # the node's default, not the data's 300 kN
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_calibrator_imports_no_rclpy() -> None:
    code = ("import sys, drill_twin.calibration, drill_twin.cli.calibrate, drill_twin.calibration.report\n"
            "assert 'rclpy' not in sys.modules, [m for m in sys.modules if 'rcl' in m]\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
