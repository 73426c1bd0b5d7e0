"""Units travel with the data: what a file states is recorded in the bag and used by
``calibrate`` unless a flag says otherwise; a flag that contradicts it is an error. The worked
lab-rig example of docs/calibration.md, run from a LAS file in ft.lbf and lbf written by lasio,
gives the fit of the CSV path in SI.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from drill_twin.cli import main
from drill_twin.cli.calibrate import read_calibration
from drill_twin.errors import ConfigError
from drill_twin.io.units import FT_M, LBF_N, UNITS, canonical_unit, resolve_unit, topic_units

ROOT = Path(__file__).resolve().parent.parent
CSV = ROOT / "bags" / "rig_lab_log.csv"
RIG = ("--stick-slip-window", "20:40", "--steady-window", "4:15", "--law", "stribeck",
       "--string", str(ROOT / "config" / "rig_lab.yaml"))


@pytest.mark.parametrize(("q", "given", "recorded", "want"), [
    ("bit speed", None, None, "rad/s"),
    ("bit speed", "rpm", None, "rpm"),
    ("bit speed", None, "RPM", "rpm"),
    ("TOB", None, "KFT.LBF", "kft.lbf"),
    ("TOB", "kft.lbf", "kft-lbf", "kft.lbf"),
    ("WOB", None, "1000 lbf", "klbf"),
    ("WOB", "kN", "weird", "kN"),
])
def test_resolve_unit_uses_the_recorded_unit_unless_told(q: str, given: str | None, recorded: str | None,
                                                         want: str) -> None:
    unit, line = resolve_unit(q, given, "--flag", recorded, "/x")
    assert unit == want
    assert line.startswith("warning:") == (recorded == "weird")


@pytest.mark.parametrize(("q", "given", "recorded", "pattern"), [
    ("TOB", "N.m", "kft.lbf", r"--flag N\.m contradicts the log, which records /x in kft\.lbf"),
    ("TOB", None, "rpm", r"records /x in rpm, which is not a TOB unit"),
    ("WOB", None, "tonnes", r"'tonnes', a unit calibrate does not know for the WOB; give --flag"),
])
def test_resolve_unit_refuses_contradictions(q: str, given: str | None, recorded: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        resolve_unit(q, given, "--flag", recorded, "/x")


def test_docs_table_gives_the_exact_factors() -> None:
    """docs/calibration.md's unit table holds the factors UNITS uses, to the last digit."""
    text = (ROOT / "docs" / "calibration.md").read_text(encoding="utf-8")
    rows = dict(re.findall(r"^\| `([^`]+)` \| [^|]+ \| `([0-9.e+-]+)`", text, re.M))
    table = {u: f for names in UNITS.values() for u, f in names.items()}
    assert set(rows) == set(table)
    for u, f in table.items():
        assert float(rows[u]) == f, u
    assert UNITS["TOB"]["kft.lbf"] == 1e3 * FT_M * LBF_N and UNITS["bit speed"]["rpm"] == math.pi / 30


def test_spellings_found_in_logs() -> None:
    for text, want in [("KFT.LBF", "kft.lbf"), ("kft-lbf", "kft.lbf"), ("ft-lbf", "ft.lbf"), ("KNM", "kN.m"),
                       ("N m", "N.m"), ("[rpm]", "rpm"), ("KLBF", "klbf"), ("kip", "klbf"), ("MS", "ms"),
                       ("N.s", None), ("degC", None)]:
        assert canonical_unit(text) == want, text


# --------------------------------------------------------------------------- the worked example from a LAS file
@pytest.fixture(scope="module")
def rig_las(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped DAQ log as a LAS 2.0 file by lasio's writer: time in ms, torque in ft.lbf,
    WOB in lbf (converted from the CSV's N m and N)."""
    import lasio

    data = np.loadtxt(CSV, delimiter=",", skiprows=1)
    las = lasio.LASFile()
    las.well["NULL"].value = -999.25
    las.append_curve("TIME", data[:, 0], unit="MS", descr="DAQ time")
    las.append_curve("BSPD", data[:, 1], unit="RPM", descr="bit speed")
    las.append_curve("TOB", data[:, 2] / UNITS["TOB"]["ft.lbf"], unit="FT.LBF", descr="torque on bit")
    las.append_curve("WOB", data[:, 3] / LBF_N, unit="LBF", descr="weight on bit")
    path = tmp_path_factory.mktemp("las") / "rig_lab_log.las"
    with open(path, "w") as fh:
        las.write(fh, version=2.0, fmt="%.12g")
    return path


@pytest.fixture(scope="module")
def las_bag(rig_las: Path) -> Path:
    out = rig_las.parent / "las_bag"
    assert main(["bag", "import", str(rig_las), "--out", str(out), "--rename", "BSPD=dmm/bit_speed",
                 "--rename", "TOB=dmm/tob", "--rename", "WOB=dmm/wob"]) == 0
    return out


def _calibrate(capsys: pytest.CaptureFixture[str], bag: Path, out: Path, *extra: str) -> tuple[int, str, str]:
    rc = main(["calibrate", "--stick-slip", str(bag), *RIG, "--out", str(out), *extra])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_las_bag_records_the_units(las_bag: Path) -> None:
    assert topic_units(las_bag) == {"/dmm/bit_speed": "rpm", "/dmm/tob": "ft.lbf", "/dmm/wob": "lbf"}


@pytest.mark.slow
def test_worked_example_from_las_matches_the_csv_path(las_bag: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    csv_bag = tmp_path / "csv_bag"
    assert main(["bag", "import", str(CSV), "--out", str(csv_bag), "--time-unit", "ms",
                 "--rename", "Bit Speed [rpm]=dmm/bit_speed", "--rename", "Torque on Bit [N m]=dmm/tob",
                 "--rename", "WOB [N]=dmm/wob"]) == 0
    capsys.readouterr()
    rc, out_csv, err = _calibrate(capsys, csv_bag, tmp_path / "csv.yaml", "--bit-speed-unit", "rpm", "--tob-unit",
                                  "N.m", "--wob-unit", "N")
    assert rc == 0, err
    rc, out_las, err = _calibrate(capsys, las_bag, tmp_path / "las.yaml")  # no unit flags: the bag's units
    assert rc == 0, err
    assert "TOB /dmm/tob in ft.lbf (the unit the log records)" in out_las
    assert "WOB /dmm/wob in lbf" in out_las
    a, b = read_calibration(tmp_path / "csv.yaml"), read_calibration(tmp_path / "las.yaml")
    for k in ("mu_s", "mu_c", "v_s_rad_s", "nu1", "nu2", "calibration.rpm"):
        assert b[k] == pytest.approx(a[k], rel=1e-5), k
    assert b["calibration.units.tob"] == "ft.lbf" and b["calibration.units.wob"] == "lbf"
    assert b["calibration.units.bit_speed"] == "rpm"


def test_a_flag_that_contradicts_the_file_is_an_error(las_bag: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.yaml"
    rc, _o, err = _calibrate(capsys, las_bag, out, "--tob-unit", "N.m")
    assert rc == 2 and err.count("\n") == 1
    assert "--tob-unit N.m contradicts the log, which records /dmm/tob in ft.lbf" in err, err
    assert not out.exists()
    rc, _o, err = _calibrate(capsys, las_bag, out, "--tob-unit", "ft.lbf", "--bit-speed-unit", "rpm",
                             "--wob-unit", "lbf", "--max-nfev", "50")  # agreeing flags are fine
    assert "contradicts" not in err


@pytest.mark.slow
def test_two_logs_in_different_recorded_units(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The paper's sample logs, the stick-slip one recorded in rpm / kft.lbf / klbf, the steady
    one in SI: no unit flag, the fit of the SI pair, and the file says which unit each log had."""
    from drill_twin.io.bags import read_float_series, write_float_bag
    from drill_twin.io.units import units_custom_data

    names = ("dmm/bit_speed", "dmm/tob", "dmm/wob")
    ss_src, st_src = ROOT / "bags" / "sample_stick_slip_245kn", ROOT / "bags" / "sample_steady_191kn"
    f = (UNITS["bit speed"]["rpm"], UNITS["TOB"]["kft.lbf"], UNITS["WOB"]["klbf"])
    s = read_float_series(ss_src, list(names))
    ss = write_float_bag(tmp_path / "ss", {n: (s[n].t_ns, s[n].values / k) for n, k in zip(names, f)},
                         custom_data=units_custom_data(dict(zip(names, ("rpm", "kft.lbf", "klbf")))))
    s = read_float_series(st_src, list(names))
    st = write_float_bag(tmp_path / "st", {n: (s[n].t_ns, s[n].values) for n in names},
                         custom_data=units_custom_data(dict(zip(names, ("rad/s", "N.m", "N")))))
    assert main(["calibrate", "--stick-slip", str(ss_src), "--steady", str(st_src), "--out", str(tmp_path / "a.yaml")]) == 0
    assert main(["calibrate", "--stick-slip", str(ss), "--steady", str(st), "--out", str(tmp_path / "b.yaml")]) == 0
    out = capsys.readouterr().out
    assert "stick-slip log: TOB /dmm/tob in kft.lbf (the unit the log records)" in out
    a, b = read_calibration(tmp_path / "a.yaml"), read_calibration(tmp_path / "b.yaml")
    for k in ("a0", "a1", "a2", "a3", "nu1", "nu2", "a0m"):
        assert b[k] == pytest.approx(a[k], rel=1e-6), k
    assert (b["calibration.units.tob"], b["calibration.units_steady.tob"]) == ("kft.lbf", "N.m")
    assert (b["calibration.units.wob"], b["calibration.units_steady.wob"]) == ("klbf", "N")
    assert "calibration.units_steady.tob" not in a  # one set of units: written once
    rc = main(["calibrate", "--stick-slip", str(ss), "--steady", str(st), "--tob-unit", "kft.lbf",
               "--out", str(tmp_path / "c.yaml")])
    err = capsys.readouterr().err
    assert rc == 2 and "--tob-unit kft.lbf contradicts the log, which records /dmm/tob in N.m" in err
