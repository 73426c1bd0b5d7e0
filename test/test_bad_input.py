"""Bad input, as a user gives it: every CLI argument and every file field.

Each case must end as ONE line ``error: ...`` on stderr and exit code 2, with no
traceback, and before any simulation, node or output file starts. The CLIs run in
process (``drill_twin.cli.main``) so that any uncaught exception fails the test with
its traceback; severity-map cases also fail if a grid point starts computing.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drill_twin.cli import main
from drill_twin.config import check_params, config_dir, load_params, load_string_config, load_stochastic, twin_config
from drill_twin.errors import ConfigError
from drill_twin.params import NODE_ONLY_PARAMS, PARAMS_BY_NAME

READ_ONLY_DIR = Path("/sys")  # not writable even by root (the suite may run as root: chmod proves nothing)
STRING_YAML = (config_dir() / "drill_string.yaml").read_text()


def _cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse errors
        rc = int(e.code or 0)
    return rc, capsys.readouterr().err


def _one_error_line(rc: int, err: str, needle: str) -> None:
    assert rc == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert needle in lines[0], lines[0]


def _file(tmp_path: Path, name: str, text: str | bytes) -> str:
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return str(p)


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any simulation started is a failure: input errors must come first."""
    import drill_twin.core.simulate as sim_core  # (the simulate command imports it when it runs)
    import drill_twin.maps as maps

    def boom(*a: object, **k: object) -> None:  # pragma: no cover - only called on failure
        raise AssertionError("work started before the input was checked")

    monkeypatch.setattr(maps, "compute_point", boom)
    monkeypatch.setattr(sim_core, "simulate", boom)


# --------------------------------------------------------------------------- simulate: flags
@pytest.mark.parametrize(("args", "needle"), [
    (["--duration", "inf"], "--duration must be a finite number"),
    (["--duration", "1e300"], "--duration = 1e+300 is outside (0, 100000]"),
    (["--duration", "nan"], "--duration must be a finite number"),
    (["--duration", "0"], "--duration = 0 is outside"),
    (["--duration", "abc"], "invalid float value: 'abc'"),
    (["--window", "inf"], "--window must be a finite number"),
    (["--window", "0"], "--window = 0 is outside"),
    (["--window", "20"], "--window 20 s is longer than --duration 5 s"),
    (["--rpm", "0"], "--rpm = 0 is outside (0, 400] [rpm]"),
    (["--rpm", "1000"], "--rpm = 1000 is outside (0, 400] [rpm]"),
    (["--rpm", "nan"], "--rpm must be a finite number"),
    (["--wob-kn", "1e9"], "--wob-kn = 1000000000 is outside [0, 2000] [kN]"),
    (["--wob-kn", "-1"], "--wob-kn = -1 is outside [0, 2000]"),
    (["--wob-kn", "inf"], "--wob-kn must be a finite number"),
    (["--seed", "-1"], "--seed = -1 is outside [0, 2147483647]"),
    (["--seed", "1099511627776"], "--seed = 1099511627776 is outside"),
    (["--seed", "1.5"], "invalid int value"),
    (["--control-rate-hz", "0.1"], "--control-rate-hz = 0.1 is outside [1, 1000] [Hz]"),
    (["--control-rate-hz", "inf"], "--control-rate-hz must be a finite number"),
    (["--control-rate-hz", "300"], "whole multiple of dt_s"),
    (["--torque-limit-knm", "0"], "--torque-limit-knm = 0 is outside (0, 10000] [kN m]"),
    (["--torque-limit-knm", "inf"], "--torque-limit-knm must be a finite number"),
    (["--controller", "pid"], "'pid'"),
    (["--start", "rest"], "invalid choice: 'rest'"),
    (["--plot", "x.xyz"], "--plot x.xyz: unsupported file type '.xyz'"),
    (["--plot", "no_such_dir/x.png"], "directory no_such_dir does not exist"),
    (["--plot", str(READ_ONLY_DIR / "x.png")], "cannot write --plot /sys/x.png"),
    (["--csv", str(READ_ONLY_DIR / "x.csv")], "cannot write --csv /sys/x.csv"),
    (["--stochastic", "table5"], "stochastic parameters file not found: table5 (give table3, table4"),
    (["--config", "/nonexistent.yaml"], "config file not found"),
    (["--config", "/"], "is not a file"),
])
def test_simulate_flags(capsys, no_work, args, needle):
    rc, err = _cli(["simulate", "--duration", "5", *args], capsys)
    _one_error_line(rc, err, needle)


# --------------------------------------------------------------------------- params files (--config)
PARAMS_CASES = [
    (b"wob_kn: 245\n\xff\xfe\n", "is not UTF-8 text (byte 0xff at offset 12)"),
    ("seed: .inf\n", "parameter seed must be a finite integer"),
    ("seed: 2.5\n", "parameter seed must be a finite integer"),
    ("seed: -3\n", "parameter seed = -3 [-] is outside"),
    ("wob_kn: .nan\n", "parameter wob_kn must be a finite number [kN], got nan"),
    ("wob_kn: .inf\n", "parameter wob_kn must be a finite number [kN], got inf"),
    ("wob_kn: true\n", "parameter wob_kn must be a finite number [kN], got True"),
    ("wob_kn: [1]\n", "parameter wob_kn must be a finite number [kN], got [1]"),
    ("wob_kn: heavy\n", "parameter wob_kn must be a finite number [kN], got 'heavy'"),
    ("wob_kn:\n", "parameter wob_kn must be a finite number [kN], got None"),
    ("wob_kn: 1e9\n", "parameter wob_kn = 1000000000.0 [kN] is outside [0.0, 2000.0]"),
    ("wob_kN: 245\n", "unknown parameter 'wob_kN': did you mean 'wob_kn'?"),
    ("stiff:\n  kq: 3.0\n", "unknown parameter 'stiff.kq': did you mean 'stiff.kp'?"),
    ("zzz_qqq: 1\n", "unknown parameter 'zzz_qqq' (see config/twin.yaml"),
    ("stochastic: yes please\n", "parameter stochastic must be bool"),
    ("strategy: 3\n", "parameter strategy must be text"),
    ("strategy: pid\n", "parameter strategy = 'pid': choose one of stiff, softspeed, ztorque"),
    ("n_pipe_elements: 2.5\n", "parameter n_pipe_elements must be a finite integer"),
    ("- wob_kn\n- 245\n", "expected a mapping at the top level"),
    ("wob_kn: [unclosed\n", "is not valid YAML"),
    ("/**:\n  ros__parameters: 3\n", "'/**: ros__parameters' must be a mapping"),
    ("/**:\n  ros__parameters:\n    wob_kn: 200.0\nwob_kn: 100.0\n", "a ROS params file holds only node sections"),
    ("1: 2\n", "parameter names must be non-empty strings"),
    ("stochastic: true\nnu1: 0.01\nnu2: 0.5\n", "sqrt(2 nu1)"),
]


@pytest.mark.parametrize(("text", "needle"), PARAMS_CASES, ids=[str(i) for i in range(len(PARAMS_CASES))])
def test_params_file_fields(tmp_path, capsys, no_work, text, needle):
    f = _file(tmp_path, "p.yaml", text)
    rc, err = _cli(["simulate", "--duration", "5", "--config", f], capsys)
    _one_error_line(rc, err, needle)


@pytest.mark.parametrize("text", [
    "use_sim_time: true\n",  # ROS's own
    "mode: realtime\nreply_timeout_s: 1.0\nflush_period_s: 0.5\n",  # the nodes' own
    "qos_overrides:\n  /clock:\n    subscription:\n      depth: 10\n",  # ROS QoS overrides
    "wob_kn: 245\n",  # an integer for a float parameter
    "wob_kn: 2e2\n",  # YAML 1.1 reads 2e2 as text; ROS reads it as a double
    "/**:\n  ros__parameters:\n    wob_kn: 191\n    use_sim_time: true\n",
])
def test_params_files_that_are_fine(tmp_path, text):
    p = check_params(load_params(_file(tmp_path, "p.yaml", text)))
    assert isinstance(p["wob_kn"], float)
    if "wob_kn" in text:
        assert p["wob_kn"] in (245.0, 200.0, 191.0)


def test_node_only_params_cover_every_node_parameter():
    """The loaders accept the nodes' own parameters by name: the list must be complete."""
    from drill_twin.ros.controller_node import CONTROLLER_NODE_PARAMS
    from drill_twin.ros.plant_node import PLANT_NODE_PARAMS

    declared = {p.name for p in (*PLANT_NODE_PARAMS, *CONTROLLER_NODE_PARAMS)}
    assert declared <= NODE_ONLY_PARAMS
    assert not (NODE_ONLY_PARAMS & set(PARAMS_BY_NAME))


def test_up_params_file_takes_an_integer_for_a_float(tmp_path):
    """``wob_kn: 245`` is refused by rclpy for a double; the document up hands the nodes fixes it,
    and a real rclpy node then reads 245.0."""
    import rclpy
    import yaml
    from rclpy.node import Node

    from drill_twin.config import ros_params_document
    from drill_twin.ros.common import declare_schema_params

    src = _file(tmp_path, "p.yaml", "wob_kn: 245\nstiff:\n  kp: 100000\n")
    doc = ros_params_document(src)
    assert doc == {"/**": {"ros__parameters": {"wob_kn": 245.0, "stiff": {"kp": 100000.0}}}}
    out = tmp_path / "ros.yaml"
    out.write_text(yaml.safe_dump(doc))
    ctx = rclpy.Context()
    rclpy.init(args=["--ros-args", "--params-file", str(out)], context=ctx)
    try:
        node = Node("plant_node", context=ctx, start_parameter_services=False)
        try:
            declare_schema_params(node, ["wob_kn", "stiff.kp"])
            assert node.get_parameter("wob_kn").value == 245.0
            assert node.get_parameter("stiff.kp").value == 100000.0
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


# --------------------------------------------------------------------------- string config files
def _string_file(tmp_path: Path, edit: str) -> str:
    text = STRING_YAML
    old, _, new = edit.partition(" => ")
    if old:
        assert old in text
        text = text.replace(old, new, 1)
    return _file(tmp_path, "string.yaml", text)


STRING_CASES = [
    ("shear_modulus_pa: 85.3e9 => shear_modulus_pa: steel", "shear_modulus_pa must be a finite number [Pa], got 'steel'"),
    ("shear_modulus_pa: 85.3e9 => shear_modulus_pa: .inf", "shear_modulus_pa must be a finite number [Pa], got inf"),
    ("shear_modulus_pa: 85.3e9 => shear_modulus: 85.3e9", "unknown key 'shear_modulus': did you mean 'shear_modulus_pa'?"),
    ("shear_modulus_pa: 85.3e9 => shear_modulus_pa: -1.0", "shear_modulus_pa must be a positive finite number"),
    ("lumping: node => lumping: 3", "lumping must be 'node' or 'half', got 3"),
    ("lumping: node => lumping: full", "string.lumping must be 'node'"),
    ("bit:                          # inertia lumped into the last node (BHA 2's)\n  do_m: 0.216\n  di_m: 0.057\n"
     "  length_m: 0.250 => bit: 3", "bit must be a mapping with do_m, di_m, length_m, got 3"),
    ("elements: 15 => elements: 2.5", "sections[0]: elements must be a finite integer"),
    ("elements: 15 => elements: [1]", "sections[0]: elements must be a finite integer"),
    ("do_m: 0.140 => do_mm: 140", "sections[0]: unknown key 'do_mm': did you mean 'do_m'?"),
    ("do_m: 0.140 => do_m: .nan", "sections[0]: do_m must be a finite number [m], got nan"),
    ("  di_m: 0.057 => ", "bit lacks di_m"),
    ("    length_m: 4733.6 => ", "sections[0] lacks length_m"),
]


@pytest.mark.parametrize(("edit", "needle"), STRING_CASES, ids=[str(i) for i in range(len(STRING_CASES))])
def test_string_config_fields(tmp_path, capsys, no_work, edit, needle):
    s = _string_file(tmp_path, edit)
    p = _file(tmp_path, "p.yaml", f"string_config_file: {s}\n")
    rc, err = _cli(["simulate", "--duration", "5", "--config", p], capsys)
    _one_error_line(rc, err, needle)


@pytest.mark.parametrize(("text", "needle"), [
    (b"sections: []\xff\n", "is not UTF-8 text"),
    ("sections: 3\nbit: {do_m: 0.2, di_m: 0.05, length_m: 0.25}\n", "'sections' must be a non-empty list"),
    ("sections: [3]\nbit: {do_m: 0.2, di_m: 0.05, length_m: 0.25}\n", "sections[0] must be a mapping"),
    ("bit: {do_m: 0.2, di_m: 0.05, length_m: 0.25}\n", "needs 'sections' and 'bit'"),
])
def test_string_config_shapes(tmp_path, text, needle):
    with pytest.raises(ConfigError) as e:
        load_string_config(_file(tmp_path, "s.yaml", text))
    assert needle in str(e.value)


def test_string_config_default_inertia_comes_from_the_schema():
    assert load_string_config().ir_kg_m2 == PARAMS_BY_NAME["ir_kg_m2"].default


# --------------------------------------------------------------------------- stochastic files
STOCH_CASES = [
    ("nu1: abc\nnu2: 0.03\na0m: 0.2\n", "parameter nu1 must be a finite number [s^2/rad^2], got 'abc'"),
    ("nu1: [1]\nnu2: 0.03\na0m: 0.2\n", "parameter nu1 must be a finite number [s^2/rad^2], got [1]"),
    ("nu1: 1e300\nnu2: 0.03\na0m: 0.2\n", "parameter nu1 = 1e+300 [s^2/rad^2] is outside"),
    ("nu1: .inf\nnu2: 0.03\na0m: 0.2\n", "parameter nu1 must be a finite number"),
    ("nu1: 0.3\nnu2: true\na0m: 0.2\n", "parameter nu2 must be a finite number"),
    ("nu1: 0.3\nnu2: 0.03\n", "lacks a0m"),
    ("nu1: 0.3\nnu2: 0.03\na0m: 0.2\nnu3: 1.0\n", "unknown parameter 'nu3': did you mean 'nu2'?"),
    (b"nu1: 0.3\nnu2: 0.03\na0m: \xe9\n", "is not UTF-8 text"),
    ("nu1: 0.01\nnu2: 0.5\na0m: 0.2\n", "sqrt(2 nu1)"),
]


@pytest.mark.parametrize(("text", "needle"), STOCH_CASES, ids=[str(i) for i in range(len(STOCH_CASES))])
def test_stochastic_file_fields(tmp_path, capsys, no_work, text, needle):
    f = _file(tmp_path, "cp.yaml", text)
    rc, err = _cli(["simulate", "--duration", "5", "--stochastic", f], capsys)
    _one_error_line(rc, err, needle)


def test_stochastic_file_may_be_a_calibration_output(tmp_path):
    f = _file(tmp_path, "cal.yaml", "/**:\n  ros__parameters:\n    a0: 0.2\n    stochastic: true\n"
                                     "    nu1: 0.3\n    nu2: 0.03\n    a0m: 0.21\n")
    sp = load_stochastic(f)
    assert (sp.nu1, sp.nu2, sp.a0m) == (0.3, 0.03, 0.21)


# --------------------------------------------------------------------------- severity-map
QUICK = ["severity-map", "--duration", "4", "--window", "2", "--no-progress"]


@pytest.mark.parametrize(("args", "needle"), [
    (["--rpm", "0"], "--rpm range '0': values must be > 0 [rpm]"),
    (["--rpm", "0:120:3"], "values must be > 0"),
    (["--rpm", "1000"], "--rpm range '1000': values must be in [0, 400] [rpm]"),
    (["--wob-kn", "1e6"], "--wob-kn range '1e6': values must be in [0, 2000] [kN]"),
    (["--wob-kn=-5:5:3"], "values must be in [0, 2000]"),
    (["--rpm", "40:200:100000000"], "N = 100000000 points is more than 10000 per axis"),
    (["--rpm", "40:200:1000", "--wob-kn", "100:300:1000"], "1000000 points (1000 x 1000), more than 100000"),
    (["--rpm", "40:200:inf"], "must be A:B:N"),
    (["--rpm", "40:200:100", "--wob-kn", "100:300:100", "--stochastic", "table3", "--realizations", "10000"],
     "10000 points x 10000 realizations"),
    (["--stochastic", "table3", "--realizations", "2000000"], "--realizations = 2000000 is outside [1, 1000000]"),
    (["--stochastic", "table3", "--percentile", "nan"], "--percentile must be a finite number"),
    (["--duration", "inf"], "--duration must be a finite number"),
    (["--duration", "1e300"], "--duration = 1e+300 is outside (0, 100000]"),
    (["--window", "nan"], "--window must be a finite number"),
    (["--seed", "-1"], "--seed = -1 is outside"),
    (["--control-rate-hz", "0.5"], "--control-rate-hz = 0.5 is outside [1, 1000]"),
    (["--workers", "100000"], "--workers = 100000 is outside [1, 1024]"),
    (["--scheduler", "somewhere"], "--scheduler 'somewhere': give 'local' or an address"),
    (["--controller", "pid"], "'pid'"),
    (["--stochastic", "NONUTF"], "is not UTF-8 text"),
    (["--stochastic", "config", "--config", "BADCFG"], "unknown parameter 'wob_kN'"),
    (["--config", "BADCFG"], "unknown parameter 'wob_kN'"),
])
def test_severity_map_flags(tmp_path, capsys, no_work, args, needle):
    subst = {"NONUTF": _file(tmp_path, "n.yaml", b"nu1: \xff\n"), "BADCFG": _file(tmp_path, "c.yaml", "wob_kN: 245\n")}
    args = [subst.get(a, a) for a in args]
    rc, err = _cli([*QUICK, "--rpm", "120", "--wob-kn", "245", *args, "--out", str(tmp_path / "m")], capsys)
    _one_error_line(rc, err, needle)


def test_severity_map_read_only_out(tmp_path, capsys, no_work):
    rc, err = _cli([*QUICK, "--rpm", "120", "--wob-kn", "245", "--out", str(READ_ONLY_DIR / "m")], capsys)
    _one_error_line(rc, err, "output directory /sys/m is not writable")


def _corrupt_nc(tmp_path: Path) -> str:
    """A real severity.nc with one byte flipped in its header, and one cut in half."""
    from drill_twin.io.maparray import write_netcdf
    from drill_twin.maps import MapResult

    res = MapResult(spec_settings={"controller": "stiff"}, rpm=np.array([100.0, 120.0]), wob_kn=np.array([191.0, 245.0]),
                    det=np.full((2, 2), 0.5), sev=None, percentile=95.0, done=np.ones((2, 2), bool))
    good = tmp_path / "good.nc"
    write_netcdf(res, good)
    data = bytearray(good.read_bytes())
    data[3] ^= 0xFF  # the version byte of the NetCDF magic
    (tmp_path / "flipped.nc").write_bytes(bytes(data))
    (tmp_path / "cut.nc").write_bytes(bytes(good.read_bytes()[: len(data) // 2]))
    return str(good)


@pytest.mark.parametrize(("args", "needle"), [
    (["GOOD", "GOOD", "--out", "x.xyz"], "--out x.xyz: unsupported file type '.xyz'"),
    (["GOOD", "GOOD", "--out", str(READ_ONLY_DIR / "c.png")], "cannot write --out /sys/c.png"),
    (["GOOD", "FLIPPED"], "is not a readable severity map"),
    (["CUT", "GOOD"], "severity map"),
    (["GOOD", "MISSING"], "no severity map file at"),
    (["GOOD"], "usage: drill-twin severity-map compare A B"),
])
def test_severity_map_compare(tmp_path, capsys, args, needle):
    good = _corrupt_nc(tmp_path)
    subst = {"GOOD": good, "FLIPPED": str(tmp_path / "flipped.nc"), "CUT": str(tmp_path / "cut.nc"),
             "MISSING": str(tmp_path / "nothing.nc")}
    out = [] if "--out" in args else ["--out", str(tmp_path / "c.png")]
    rc, err = _cli(["severity-map", "compare", *[subst.get(a, a) for a in args], *out], capsys)
    _one_error_line(rc, err, needle)


# --------------------------------------------------------------------------- bag
@pytest.fixture
def small_bag(tmp_path: Path) -> Path:
    from drill_twin.io import write_float_bag

    t = 1_000_000_000 + np.arange(5, dtype=np.int64) * 20_000_000
    return write_float_bag(tmp_path / "bag", {"dmm/tob": (t, np.arange(5.0))})


@pytest.mark.parametrize(("args", "needle"), [
    (["info", "MISSING"], "no such bag"),
    (["info", "NOTABAG"], "not a bag"),
    (["repair", "MISSING"], "no such bag"),
    (["export", "BAG", "--out", str(READ_ONLY_DIR / "x.csv")], "cannot write --out /sys/x.csv"),
    (["export", "BAG", "--out", "EXISTS"], "exists already"),
    (["export", "BAG", "--out", "x.csv", "--topics", "bad topic"], "--topics 'bad topic' is not a valid ROS topic"),
    (["export", "BAG", "--out", "x.csv", "--topics", "/no/such"], "not in"),
    (["import", "HUGE_T", "--out", "NEW"], "past 2262"),
    (["import", "CSV", "--out", "NEW", "--t0-ns", "100000000000000000000"], "past 2262"),
])
def test_bag_arguments(tmp_path, capsys, small_bag, args, needle):
    subst = {"MISSING": str(tmp_path / "none"), "NOTABAG": _file(tmp_path, "x.txt", "hello"), "BAG": str(small_bag),
             "EXISTS": _file(tmp_path, "e.csv", "t_ns\n"), "HUGE_T": _file(tmp_path, "h.csv", "t,a\n1e30,1\n"),
             "CSV": _file(tmp_path, "ok.csv", "t,a\n0,1\n1,2\n"), "NEW": str(tmp_path / "new_bag")}
    rc, err = _cli(["bag", *[subst.get(a, a) for a in args]], capsys)
    _one_error_line(rc, err, needle)


# --------------------------------------------------------------------------- up, record, play
@pytest.mark.parametrize(("args", "needle"), [
    (["up", "--namespace", "bad ns"], "--namespace 'bad ns' is not a valid ROS namespace"),
    (["up", "--namespace", "/rig1/"], "is not a valid ROS namespace"),
    (["up", "--duration", "inf"], "--duration must be a finite number"),
    (["up", "--record", "REC", "--topics", "bad topic"], "--topics 'bad topic' is not a valid ROS topic"),
    (["record", "--out", "REC", "--topics", "bad topic"], "--topics 'bad topic' is not a valid ROS topic"),
    (["record", "--out", "REC", "--topics", "1abc"], "is not a valid ROS topic"),
    (["record", "--out", "REC", "--duration-s", "inf"], "--duration-s must be a finite number"),
    (["record", "--out", "REC", "--duration-s", "0"], "--duration-s = 0 is outside"),
    (["play", "BAG", "--remap", "a:=bad name"], "--remap 'bad name' is not a valid ROS topic"),
    (["play", "BAG", "--remap", "a"], "--remap 'a' must look like OLD:=NEW"),
    (["play", "BAG", "--rate", "0"], "--rate = 0 is outside"),
    (["play", "BAG", "--rate", "inf"], "--rate must be a finite number"),
    (["play", "BAG", "--start-s", "nan"], "--start-s must be a finite number"),
    (["play", "BAG", "--wait-s", "-1"], "--wait-s = -1 is outside"),
])
def test_graph_commands_check_arguments_before_starting(tmp_path, capsys, small_bag, args, needle):
    subst = {"REC": str(tmp_path / "rec"), "BAG": str(small_bag)}
    rc, err = _cli([subst.get(a, a) for a in args], capsys)
    _one_error_line(rc, err, needle)
    assert not (tmp_path / "rec").exists()


def test_override_values_are_checked_like_file_values():
    with pytest.raises(ConfigError, match="unknown parameter 'wob_kN': did you mean 'wob_kn'"):
        twin_config({"wob_kN": 200.0})
    assert math.isclose(twin_config({"wob_kn": 200}).wob_kn, 200.0)


@pytest.mark.parametrize(("out", "needle"), [(str(READ_ONLY_DIR / "cal.yaml"), "cannot write --out"),
                                             ("cal.txt", "unsupported file type")])
def test_calibrate_out_is_checked_before_any_work(tmp_path, capsys, out, needle):
    root = Path(__file__).resolve().parent.parent / "bags"
    rc, err = _cli(["calibrate", "--stick-slip", str(root / "sample_stick_slip_245kn"), "--steady",
                    str(root / "sample_steady_191kn"), "--out", out if out.startswith("/") else str(tmp_path / out)],
                   capsys)
    _one_error_line(rc, err, needle)
