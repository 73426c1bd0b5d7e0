"""``bag import`` of field logs as other tools write them: LAS 2.0 by lasio's own writer,
WITSML 1.4.1.1 shaped like the standard's examples, DLIS by dliswriter, and CSV as surface
systems export it (units row, ';' with decimal commas, ISO-8601 times). Nulls are dropped and
counted, a time that goes backwards is refused naming its row, ``--rename`` works for every
format, and the units a file states travel with the bag to ``calibrate``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from drill_twin.cli import main
from drill_twin.io.bags import read_float_series
from drill_twin.io.fieldimport import sniff_format
from drill_twin.io.units import LBF_N, topic_units

T0 = 1_796_000_000_000_000_000  # 2026-11-29T..Z [ns]


def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    rc = main(list(args))
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _one_error(rc: int, err: str, pattern: str) -> None:
    assert rc == 2 and err.count("\n") == 1 and err.startswith("error: "), err
    assert re.search(pattern, err), err


def _surface(n: int = 200, seed: int = 3) -> dict[str, np.ndarray]:
    """A surface log at 10 Hz: rpm with a stick-slip-like swing, torque in kft.lbf, WOB in klbf,
    through a first-order sensor filter, with coloured noise (not our model's output)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.1
    noise = np.zeros(n)
    for k in range(1, n):  # AR(1) noise
        noise[k] = 0.9 * noise[k - 1] + rng.normal(0, 0.3)
    rpm = 120 + 40 * np.sin(2 * np.pi * 0.2 * t) + noise
    tq = 8.0 + 1.5 * np.cos(2 * np.pi * 0.2 * t) + 0.05 * noise
    wob = 40 + 0.2 * noise
    for x in (rpm, tq, wob):  # sensor low-pass
        for k in range(1, n):
            x[k] = 0.7 * x[k] + 0.3 * x[k - 1]
    return {"t": t, "rpm": rpm, "tq": tq, "wob": wob}


# --------------------------------------------------------------------------- LAS (lasio's writer)
def _write_las(path: Path, t: np.ndarray, curves: dict[str, tuple[str, np.ndarray]], index_unit: str = "S",
               index: str = "TIME") -> Path:
    import lasio

    las = lasio.LASFile()
    las.append_curve(index, t, unit=index_unit, descr="elapsed time")
    for name, (unit, v) in curves.items():
        las.append_curve(name, v, unit=unit)
    las.well["NULL"].value = -999.25
    with open(path, "w") as fh:
        las.write(fh, version=2.0, fmt="%.10g")
    return path


def test_las_written_by_lasio_imports_with_units_and_nulls(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s = _surface()
    rpm = s["rpm"].copy()
    rpm[[5, 17, 60]] = -999.25  # the header's NULL
    las = _write_las(tmp_path / "well.las", s["t"], {"RPM": ("RPM", rpm), "TQA": ("KFT.LBF", s["tq"]),
                                                       "WOBA": ("KLBF", s["wob"])})
    assert sniff_format(las) == "las"
    las_txt = las.with_suffix(".txt")  # chosen by content, not by name
    las_txt.write_bytes(las.read_bytes())
    rc, out, err = _cli(capsys, "bag", "import", str(las_txt), "--out", str(tmp_path / "b"),
                        "--rename", "RPM=dmm/bit_speed", "--rename", "TQA=dmm/tob")
    assert rc == 0, err
    assert "format: las" in out and "RPM 3 (3 null (-999.25))" in out
    got = read_float_series(tmp_path / "b", ["dmm/bit_speed", "dmm/tob", "WOBA"])
    keep = np.ones(len(rpm), bool)
    keep[[5, 17, 60]] = False
    np.testing.assert_allclose(got["dmm/bit_speed"].values, rpm[keep], rtol=1e-9)
    np.testing.assert_array_equal(got["dmm/bit_speed"].t_ns, np.rint(s["t"][keep] * 1e9).astype(np.int64))
    assert len(got["dmm/tob"].values) == len(rpm)
    assert topic_units(tmp_path / "b") == {"/dmm/bit_speed": "rpm", "/dmm/tob": "kft.lbf", "/WOBA": "klbf"}
    assert re.search(r"/dmm/tob .* s  \[kft\.lbf\]$", out, re.M)  # bag info shows the recorded unit
    assert main(["bag", "info", "--json", str(tmp_path / "b")]) == 0
    import json

    doc = json.loads(capsys.readouterr().out)
    assert {t["name"]: t["unit"] for t in doc["topics"]} == {"/dmm/bit_speed": "rpm", "/dmm/tob": "kft.lbf",
                                                             "/WOBA": "klbf"}


def test_las_depth_index_and_contradicting_time_unit_are_refused(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    s = _surface(20)
    depth = _write_las(tmp_path / "d.las", 1000 + s["t"], {"RPM": ("RPM", s["rpm"])}, index_unit="M", index="DEPT")
    _one_error(*_cli(capsys, "bag", "import", str(depth), "--out", str(tmp_path / "b"))[::2],
               r"index curve DEPT is in 'M' \(depth\).*time-indexed")
    ms = _write_las(tmp_path / "ms.las", s["t"] * 1e3, {"RPM": ("RPM", s["rpm"])}, index_unit="MS")
    _one_error(*_cli(capsys, "bag", "import", str(ms), "--out", str(tmp_path / "b"), "--time-unit", "s")[::2],
               r"--time-unit s contradicts the index curve TIME \[MS\]")
    rc, out, err = _cli(capsys, "bag", "import", str(ms), "--out", str(tmp_path / "b"))
    assert rc == 0, err
    got = read_float_series(tmp_path / "b", ["RPM"])["RPM"]
    assert int(got.t_ns[1] - got.t_ns[0]) == 100_000_000  # 100 ms, read from the index unit
    assert not (tmp_path / "c").exists()


# --------------------------------------------------------------------------- WITSML 1.4.1.1
def _witsml(rows: list[str], index_type: str = "date time") -> str:
    return f"""<?xml version="1.0" encoding="utf-8"?>
<logs xmlns="http://www.witsml.org/schemas/1series" xmlns:xlink="http://www.w3.org/1999/xlink"
      xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" version="1.4.1.1">
  <documentInfo><documentName>surface export</documentName></documentInfo>
  <log uidWell="W-12" uidWellbore="B-01" uid="L-0001">
    <nameWell>6507/7-A-42</nameWell>
    <nameWellbore>A-42</nameWellbore>
    <name>Surface 1 s data</name>
    <objectGrowing>false</objectGrowing>
    <serviceCompany>Rig contractor</serviceCompany>
    <runNumber>1</runNumber>
    <creationDate>2026-12-01T08:00:00.000Z</creationDate>
    <indexType>{index_type}</indexType>
    <direction>increasing</direction>
    <indexCurve>TIME</indexCurve>
    <nullValue>-999.25</nullValue>
    <logCurveInfo uid="lci-1">
      <mnemonic>TIME</mnemonic>
      <unit>{'s' if index_type == 'elapsed time' else ''}</unit>
      <typeLogData>{'date time' if index_type == 'date time' else 'double'}</typeLogData>
    </logCurveInfo>
    <logCurveInfo uid="lci-2">
      <mnemonic>RPM</mnemonic><classWitsml>rotary speed</classWitsml><unit>rpm</unit>
      <nullValue>-999.25</nullValue><curveDescription>Surface RPM</curveDescription><typeLogData>double</typeLogData>
    </logCurveInfo>
    <logCurveInfo uid="lci-3">
      <mnemonic>TQA</mnemonic><unit>kft.lbf</unit><nullValue>-9999</nullValue><typeLogData>double</typeLogData>
    </logCurveInfo>
    <logCurveInfo uid="lci-4">
      <mnemonic>WOBA</mnemonic><unit>klbf</unit><typeLogData>double</typeLogData>
    </logCurveInfo>
    <logData>
      <mnemonicList>TIME,RPM,TQA,WOBA</mnemonicList>
      <unitList>{'s' if index_type == 'elapsed time' else 'unitless'},rpm,kft.lbf,klbf</unitList>
{chr(10).join(f'      <data>{r}</data>' for r in rows)}
    </logData>
    <commonData><dTimCreation>2026-12-01T08:00:00.000Z</dTimCreation></commonData>
  </log>
</logs>
"""


def test_witsml_time_log_imports_with_iso_times_units_and_nulls(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    s = _surface(60)
    rows = []
    for k in range(60):
        rpm = "-999.25" if k == 7 else f"{s['rpm'][k]:.4f}"
        tq = "-9999" if k in (3, 4) else f"{s['tq'][k]:.4f}"
        wob = "" if k == 10 else f"{s['wob'][k]:.3f}"
        rows.append(f"2026-12-01T09:00:{k * 0.1:06.3f}+01:00,{rpm},{tq},{wob}")
    f = tmp_path / "log.xml"
    f.write_text(_witsml(rows))
    assert sniff_format(f) == "witsml"
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "b"), "--rename", "RPM=dmm/bit_speed")
    assert rc == 0, err
    assert "format: witsml" in out
    assert "RPM 1 (1 null (-999.25))" in out and "TQA 2 (2 null (-9999))" in out and "WOBA 1 (1 empty)" in out
    got = read_float_series(tmp_path / "b", ["dmm/bit_speed", "TQA", "WOBA"])
    t0 = 1796112000 * 10**9  # 2026-12-01T08:00:00Z: +01:00 taken off
    assert int(got["TQA"].t_ns[0]) == t0 and int(got["TQA"].t_ns[-1] - got["TQA"].t_ns[0]) == 5_900_000_000
    assert len(got["dmm/bit_speed"].values) == 59 and len(got["TQA"].values) == 58 and len(got["WOBA"].values) == 59
    np.testing.assert_allclose(got["WOBA"].values[:3], np.round(s["wob"][:3], 3))
    assert topic_units(tmp_path / "b") == {"/dmm/bit_speed": "rpm", "/TQA": "kft.lbf", "/WOBA": "klbf"}


def test_witsml_elapsed_time_and_depth_logs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "el.xml"
    f.write_text(_witsml([f"{k * 0.5},{100 + k},{5 + k / 10},{30}" for k in range(20)], "elapsed time"))
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "b"))
    assert rc == 0, err
    assert int(np.diff(read_float_series(tmp_path / "b", ["RPM"])["RPM"].t_ns)[0]) == 500_000_000
    d = tmp_path / "depth.xml"
    d.write_text(_witsml(["1000.0,100,5,30"], "measured depth"))
    _one_error(*_cli(capsys, "bag", "import", str(d), "--out", str(tmp_path / "c"))[::2],
               r"indexed by 'measured depth'.*needs a time log")


# --------------------------------------------------------------------------- DLIS (dliswriter)
_DLIS_SCRIPT = """
import json, sys, numpy as np
from dliswriter import DLISFile
spec = json.load(open(sys.argv[2]))
d = np.load(sys.argv[3])
f = DLISFile()
lf = f.add_logical_file()
lf.add_origin("ORIGIN")
for frame, index_type, chans in spec:
    objs = [lf.add_channel(n, data=d[frame + "/" + n], units=u, dataset_name=frame + "/" + n) for n, u in chans]
    lf.add_frame(frame, channels=tuple(objs), index_type=index_type)
f.write(sys.argv[1], output_chunk_size=2**20)  # its default allocates a 4 GiB buffer
"""


def _write_dlis(path: Path, frame: str, index_type: str, channels: list[tuple[str, str, np.ndarray]],
                more: tuple[tuple[str, str, list[tuple[str, str, np.ndarray]]], ...] = ()) -> Path:
    """A DLIS file written by dliswriter, one frame per (name, index type, channels) (in a child
    process: its progress bar keeps the stderr it first saw, which pytest's capture closes)."""
    import json
    import subprocess
    import sys

    frames = ((frame, index_type, channels), *more)
    data = path.with_suffix(".npz")
    np.savez(data, **{f"{fr}/{n}": v for fr, _t, ch in frames for n, _u, v in ch})
    spec = path.with_suffix(".json")
    spec.write_text(json.dumps([[fr, t, [[n, u] for n, u, _v in ch]] for fr, t, ch in frames]))
    subprocess.run([sys.executable, "-c", _DLIS_SCRIPT, str(path), str(spec), str(data)], check=True,
                   capture_output=True)
    return path


def test_dlis_written_by_dliswriter_imports_by_content(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s = _surface(150)
    tq = s["tq"].copy()
    tq[[2, 99]] = -999.25  # DLIS tools' customary absent value
    path = _write_dlis(tmp_path / "memory_dump.bin", "MAIN", "NON-STANDARD",  # no telling extension
                       [("TIME", "ms", s["t"] * 1e3), ("SRPM", "rpm", s["rpm"]), ("STOR", "kft.lbf", tq)])
    assert sniff_format(path) == "dlis"
    rc, out, err = _cli(capsys, "bag", "import", str(path), "--out", str(tmp_path / "b"), "--rename", "STOR=dmm/tob")
    assert rc == 0, err
    assert "format: dlis" in out and "STOR 2 (2 null (-999.25))" in out
    got = read_float_series(tmp_path / "b", ["SRPM", "dmm/tob"])
    np.testing.assert_allclose(got["SRPM"].values, s["rpm"], rtol=1e-12)
    assert int(np.diff(got["SRPM"].t_ns)[0]) == 100_000_000 and len(got["dmm/tob"].values) == 148
    assert topic_units(tmp_path / "b") == {"/SRPM": "rpm", "/dmm/tob": "kft.lbf"}


def test_dlis_depth_frame_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _write_dlis(tmp_path / "d.dlis", "DEPTHFRAME", "BOREHOLE-DEPTH",
                [("DEPT", "m", 1000 + np.arange(10.0)), ("GR", "gAPI", np.arange(10.0))])
    _one_error(*_cli(capsys, "bag", "import", str(tmp_path / "d.dlis"), "--out", str(tmp_path / "b"))[::2],
               r"no time-indexed frame.*DEPTHFRAME \(index DEPT \[m\]")


# --------------------------------------------------------------------------- CSV as surface systems export it
def test_surface_csv_with_units_row_decimal_commas_and_iso_times(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    s = _surface(100)
    lines = ["Date Time;Surface RPM;Surface Torque;Hook Load;WOB", ";rpm;kft-lbf;klbf;klbf"]
    for k in range(100):
        sep = "T" if k % 2 else " "
        wob = "-999.25" if k in (11, 12) else f"{s['wob'][k]:.3f}"
        row = f"2026-12-01{sep}08:00:{k * 0.1:06.3f};{s['rpm'][k]:.3f};{s['tq'][k]:.4f};{250 + k / 10:.1f};{wob}"
        lines.append(row.replace(".", ","))  # decimal commas everywhere, in the times too (ISO 8601 allows it)
    f = tmp_path / "export.csv"
    f.write_text("\n".join(lines) + "\n", encoding="utf-8")
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "b"), "--decimal", ",",
                        "--rename", "Surface RPM=dmm/bit_speed", "--rename", "Surface Torque=dmm/tob",
                        "--rename", "WOB=dmm/wob")
    assert rc == 0, err
    assert "units row: line 2" in out and "WOB 2 (2 null (-999.25))" in out and "taken as UTC" in out
    got = read_float_series(tmp_path / "b", ["dmm/bit_speed", "dmm/tob", "dmm/wob", "hook_load"])
    np.testing.assert_allclose(got["dmm/bit_speed"].values, np.round(s["rpm"], 3), rtol=1e-12)
    assert int(got["dmm/tob"].t_ns[0]) == 1796112000 * 10**9
    np.testing.assert_array_equal(np.diff(got["dmm/tob"].t_ns), 100_000_000)
    assert len(got["dmm/wob"].values) == 98
    assert topic_units(tmp_path / "b") == {"/dmm/bit_speed": "rpm", "/dmm/tob": "kft.lbf", "/hook_load": "klbf",
                                           "/dmm/wob": "klbf"}


def test_csv_epoch_times_delimiter_nulls_and_units_row_flag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "e.tsv"
    f.write_text("epoch_ms\trpm\ttq\n" + "".join(f"{1796112000000 + 20 * k}\t{120 + k}\t{-9999 if k == 3 else 5}\n"
                                                 for k in range(50)))
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "b"), "--time-unit", "ms",
                        "--delimiter", "tab", "--null", "-9999")
    assert rc == 0, err
    got = read_float_series(tmp_path / "b", ["rpm", "tq"])
    assert int(got["rpm"].t_ns[0]) == 1796112000 * 10**9 and len(got["tq"].values) == 49 and "tq 1 (1 null" in out
    # a units row whose cells look like numbers is only taken as one when told
    g = tmp_path / "u.csv"
    g.write_text("t,rpm\n1,2\n0,120\n0.5,121\n")
    rc, out, err = _cli(capsys, "bag", "import", str(g), "--out", str(tmp_path / "c"), "--units-row")
    assert rc == 0 and "units row: line 2" in out
    # --null replaces the defaults: -999.25 is then a sample
    h = tmp_path / "n.csv"
    h.write_text("t,v\n0,1\n1,-999.25\n2,-7\n")
    rc, out, err = _cli(capsys, "bag", "import", str(h), "--out", str(tmp_path / "d"), "--null", "-7")
    assert rc == 0 and read_float_series(tmp_path / "d", ["v"])["v"].values.tolist() == [1.0, -999.25]


@pytest.mark.parametrize(("text", "args", "pattern"), [
    ("t;a\n0;1,5\n0,5;1,5\n", [], r"'1,5' is not a number \(decimal commas\? give --decimal ,\)"),
    ("time;rpm\n0,1;3\n", ["--decimal", ",", "--delimiter", ","], r"--delimiter ',': give one character other than"),
    ("t,a\ns,rpm\n0,1\n", ["--time-unit", "ms"], r"--time-unit ms contradicts the file's time unit 's'"),
    ("t,a\n2026-12-01T08:00:00Z,1\n5,2\n", [], r":3: time '5' is not an ISO-8601 date-time"),
    ("t,a\n0,1\n1,-999.25\n", [], None),
], ids=["decimal-comma-hint", "delimiter-is-decimal", "time-unit-contradiction", "mixed-times", "all-null-ok"])
def test_csv_bad_inputs_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, args: list[str],
                                     pattern: str | None) -> None:
    f = tmp_path / "x.csv"
    f.write_text(text)
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "b"), *args)
    if pattern is None:
        assert rc == 0 and "a 1 (1 null (-999.25))" in out
        return
    _one_error(rc, err, pattern)
    assert not (tmp_path / "b").exists()


# --------------------------------------------------------------------------- time going backwards (hostile run)
def test_time_going_backwards_is_refused_naming_the_first_row(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    t = np.arange(1600) * 0.02
    t[100:200] = t[100:200][::-1]  # 100 rows reversed
    t[1000:] -= 30.0  # then a 30 s jump back
    f = tmp_path / "hostile.csv"
    f.write_text("t_s,rpm\n" + "".join(f"{x:.2f},{120 + k % 7}\n" for k, x in enumerate(t + 40)))
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "b"))
    _one_error(rc, err, r"hostile\.csv: line 103: time t_s goes backwards \(43\.96 s after 43\.98 s .*sort the log")
    assert not (tmp_path / "b").exists()


def test_las_time_going_backwards_names_the_data_row(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    t = np.arange(10) * 0.5
    t[6] = 0.1
    las = _write_las(tmp_path / "b.las", t, {"RPM": ("RPM", np.full(10, 100.0))})
    _one_error(*_cli(capsys, "bag", "import", str(las), "--out", str(tmp_path / "b"))[::2],
               r"data row 7: time TIME goes backwards")


def test_non_csv_options_are_refused_for_other_formats(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    las = _write_las(tmp_path / "a.las", np.arange(5.0), {"RPM": ("RPM", np.full(5, 100.0))})
    _one_error(*_cli(capsys, "bag", "import", str(las), "--out", str(tmp_path / "b"), "--decimal", ",")[::2],
               r"--decimal: only for CSV files; .* is LAS")


def test_lbf_is_exact() -> None:
    assert LBF_N == 0.45359237 * 9.80665
    assert abs(LBF_N - 4.4482216152605) < 1e-15


def test_csv_decimal_epoch_seconds_are_exact_to_the_ns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "epoch.csv"
    f.write_text("unix_s;rpm\n" + "".join(f"1796112000,{k:09d};120,5\n" for k in range(0, 50_000_000, 1_000_000)))
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "b"), "--decimal", ",")
    assert rc == 0, err
    got = read_float_series(tmp_path / "b", ["rpm"])["rpm"]
    np.testing.assert_array_equal(got.t_ns, 1796112000 * 10**9 + np.arange(0, 50_000_000, 1_000_000))
    np.testing.assert_array_equal(got.values, 120.5)


def test_a_header_time_unit_is_the_time_unit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``Time [ms]`` means milliseconds (a DAQ export's usual header); a --time-unit that contradicts it is refused."""
    from drill_twin.io import bag_info

    f = tmp_path / "h.csv"
    f.write_text("Time [ms],rpm\n" + "".join(f"{k},30\n" for k in range(50)))
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "b"))
    assert rc == 0 and "note: times read in ms, as the time column's header 'Time [ms]' says" in out
    assert "warning:" not in out, out
    info = bag_info(tmp_path / "b")
    assert info.end_ns - info.start_ns == 49_000_000, (info.start_ns, info.end_ns)  # 50 samples at 1 kHz
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "c"), "--time-unit", "ms")
    assert rc == 0 and "time column's header" not in out
    _one_error(*_cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "d"), "--time-unit", "s")[::2],
               r"--time-unit s contradicts the file's time unit 'ms' \(column 'Time \[ms\]', in its header\)")


def test_witsml_data_delimiter_and_131_column_index(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    doc = _witsml([f"{k}|{100 + k}|{5 + k / 10}|30" for k in range(10)], "elapsed time")
    f = tmp_path / "pipe.xml"
    f.write_text(doc.replace("<nullValue>-999.25</nullValue>\n    <logCurveInfo",
                             "<nullValue>-999.25</nullValue>\n    <dataDelimiter>|</dataDelimiter>\n    <logCurveInfo", 1))
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "b"))
    assert rc == 0, err
    assert read_float_series(tmp_path / "b", ["TQA"])["TQA"].values[3] == pytest.approx(5.3)
    # 1.3.1: no mnemonicList; the columns are numbered by columnIndex, here not in document order
    old = """<?xml version="1.0"?>
<logs xmlns="http://www.witsml.org/schemas/131" version="1.3.1.1"><log uid="x">
  <indexType>elapsed time</indexType><indexCurve columnIndex="1">TIME</indexCurve>
  <logCurveInfo uid="b"><mnemonic>RPM</mnemonic><unit>rpm</unit><columnIndex>3</columnIndex></logCurveInfo>
  <logCurveInfo uid="a"><mnemonic>TIME</mnemonic><unit>s</unit><columnIndex>1</columnIndex></logCurveInfo>
  <logCurveInfo uid="c"><mnemonic>TQ</mnemonic><unit>kN.m</unit><columnIndex>2</columnIndex></logCurveInfo>
  <logData><data>0,5.5,120</data><data>1,5.6,121</data></logData>
</log></logs>
"""
    g = tmp_path / "old.xml"
    g.write_text(old)
    rc, out, err = _cli(capsys, "bag", "import", str(g), "--out", str(tmp_path / "c"))
    assert rc == 0, err
    got = read_float_series(tmp_path / "c", ["RPM", "TQ"])
    assert got["RPM"].values.tolist() == [120.0, 121.0] and got["TQ"].values.tolist() == [5.5, 5.6]
    assert topic_units(tmp_path / "c") == {"/RPM": "rpm", "/TQ": "kN.m"}


def test_export_writes_the_units_row_and_import_reads_it_back(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    s = _surface(30)
    las = _write_las(tmp_path / "w.las", s["t"], {"RPM": ("RPM", s["rpm"]), "TQA": ("KFT.LBF", s["tq"])})
    assert main(["bag", "import", str(las), "--out", str(tmp_path / "a"), "--t0-ns", str(T0)]) == 0
    assert main(["bag", "export", str(tmp_path / "a"), "--out", str(tmp_path / "a.csv")]) == 0
    head = (tmp_path / "a.csv").read_text().splitlines()[:2]
    assert head == ["t_ns,/RPM,/TQA", "ns,rpm,kft.lbf"]
    capsys.readouterr()
    rc, out, err = _cli(capsys, "bag", "import", str(tmp_path / "a.csv"), "--out", str(tmp_path / "b"))
    assert rc == 0, err
    a, b = read_float_series(tmp_path / "a", ["RPM", "TQA"]), read_float_series(tmp_path / "b", ["RPM", "TQA"])
    for k in a:
        np.testing.assert_array_equal(a[k].t_ns, b[k].t_ns)
        np.testing.assert_array_equal(a[k].values, b[k].values)
    assert topic_units(tmp_path / "b") == topic_units(tmp_path / "a") == {"/RPM": "rpm", "/TQA": "kft.lbf"}


def test_dlisio_warnings_become_a_note_not_stderr(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s = _surface(20)
    path = _write_dlis(tmp_path / "w.dlis", "MAIN", "NON-STANDARD",
                       [("TIME", "s", s["t"]), ("SRPM", "rpm", s["rpm"])])
    raw = path.read_bytes()
    assert raw.count(b"MAIN") >= 2
    path.write_bytes(raw.replace(b"MAIN", b"MAI\x99"))  # a frame name that is not UTF-8, everywhere it stands
    rc, out, err = _cli(capsys, "bag", "import", str(path), "--out", str(tmp_path / "b"))
    assert rc == 0 and err == "", err
    assert "note: dlisio warned" in out
    np.testing.assert_allclose(read_float_series(tmp_path / "b", ["SRPM"])["SRPM"].values, s["rpm"], rtol=1e-12)


def test_windows_1252_export_and_binary_junk(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "de.csv"
    f.write_bytes("Zeit [s];Drehzahl [U/min];Temp [°C]\n0;120,5;20\n1;121,5;21\n".encode("cp1252"))
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "b"), "--decimal", ",",
                        "--rename", "Drehzahl [U/min]=dmm/bit_speed")
    assert rc == 0, err
    assert "read as Windows-1252" in out and "'Temp [°C]' -> topic temp_c" in out
    assert topic_units(tmp_path / "b") == {"/dmm/bit_speed": "rpm", "/temp_c": "°C"}
    assert read_float_series(tmp_path / "b", ["dmm/bit_speed"])["dmm/bit_speed"].values.tolist() == [120.5, 121.5]
    junk = tmp_path / "junk.bin"
    junk.write_bytes(bytes(range(256)) * 4)
    _one_error(*_cli(capsys, "bag", "import", str(junk), "--out", str(tmp_path / "c"))[::2],
               r"not a LAS, WITSML or DLIS file, and not text for a CSV")


def test_dlis_frame_and_witsml_log_are_chosen_by_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s = _surface(40)
    path = _write_dlis(tmp_path / "two.dlis", "SLOW", "NON-STANDARD", [("TIME", "s", s["t"]), ("SRPM", "rpm", s["rpm"])],
                       more=(("FAST", "NON-STANDARD", [("TIME", "ms", s["t"] * 100), ("STOR", "kN.m", s["tq"])]),))
    rc, out, err = _cli(capsys, "bag", "import", str(path), "--out", str(tmp_path / "a"))
    assert rc == 0, err
    assert "2 frames in the file: read frame SLOW" in out and "give --frame NAME for another (FAST)" in out
    rc, out, err = _cli(capsys, "bag", "import", str(path), "--out", str(tmp_path / "b"), "--frame", "FAST")
    assert rc == 0, err
    got = read_float_series(tmp_path / "b", ["STOR"])["STOR"]
    assert int(np.diff(got.t_ns)[0]) == 10_000_000 and topic_units(tmp_path / "b") == {"/STOR": "kN.m"}
    _one_error(*_cli(capsys, "bag", "import", str(path), "--out", str(tmp_path / "c"), "--frame", "NOPE")[::2],
               r"no frame 'NOPE'; the frames are: SLOW, FAST")
    _one_error(*_cli(capsys, "bag", "import", str(path), "--out", str(tmp_path / "c"), "--log", "x")[::2],
               r"--log: only for WITSML files; .* is DLIS")
    doc = _witsml([f"{k * 0.5},{100 + k},{5},{30}" for k in range(4)], "elapsed time")
    two = doc.replace("</log>\n</logs>", "</log>\n" + doc[doc.index("  <log "):doc.index("</logs>")]
                      .replace('uid="L-0001"', 'uid="L-0002"').replace("Surface 1 s data", "Second log")
                      .replace(">100<", ">7<").replace(",100,", ",7,") + "</logs>")
    f = tmp_path / "two.xml"
    f.write_text(two)
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "w1"))
    assert rc == 0 and "2 logs in the file ('Surface 1 s data', 'Second log'): importing the first" in out
    rc, out, err = _cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "w2"), "--log", "L-0002")
    assert rc == 0, err
    assert read_float_series(tmp_path / "w2", ["RPM"])["RPM"].values[0] == 7.0
    assert read_float_series(tmp_path / "w1", ["RPM"])["RPM"].values[0] == 100.0
    _one_error(*_cli(capsys, "bag", "import", str(f), "--out", str(tmp_path / "w3"), "--log", "nope")[::2],
               r"no log named 'nope' \(name or uid\); the logs are 'Surface 1 s data', 'Second log'")
