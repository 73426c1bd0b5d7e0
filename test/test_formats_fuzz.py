"""Fuzzing ``bag import``'s readers: truncations and byte flips of a LAS file (lasio's writer),
a WITSML log, a surface CSV and a DLIS file (dliswriter). Every input must either import or
give one ``BagError`` line: never another exception (a CLI traceback). Derandomized and bounded."""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_formats_import import _surface, _witsml, _write_dlis, _write_las

from drill_twin.errors import BagError
from drill_twin.io.fieldimport import import_log

FUZZ = settings(max_examples=200, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    d = tmp_path_factory.mktemp("seeds")
    s = _surface(40)
    las = _write_las(d / "s.las", s["t"], {"RPM": ("RPM", s["rpm"]), "TQ": ("KFT.LBF", s["tq"])})
    xml = d / "s.xml"
    xml.write_text(_witsml([f"2026-12-01T09:00:{k * 0.1:06.3f}Z,{s['rpm'][k]:.3f},{s['tq'][k]:.3f},{s['wob'][k]:.2f}"
                            for k in range(40)]))
    csv = d / "s.csv"
    csv.write_text("Date Time;RPM;TQ\n;rpm;kft.lbf\n" + "".join(
        f"2026-12-01T08:00:{k * 0.1:06.3f};{s['rpm'][k]:.3f};{s['tq'][k]:.3f}\n".replace(".", ",") for k in range(40)))
    dlis = _write_dlis(d / "s.dlis", "MAIN", "NON-STANDARD",
                       [("TIME", "s", s["t"]), ("SRPM", "rpm", s["rpm"]), ("STOR", "kft.lbf", s["tq"])])
    return {"las": las.read_bytes(), "witsml": xml.read_bytes(), "csv": csv.read_bytes(), "dlis": dlis.read_bytes()}


@FUZZ
@given(which=st.sampled_from(["las", "witsml", "csv", "dlis"]), data=st.data())
def test_fuzz_import(tmp_path: Path, seeds: dict[str, bytes], which: str, data: st.DataObject) -> None:
    raw = bytearray(seeds[which])
    raw = raw[:data.draw(st.integers(min_value=0, max_value=len(raw)), label="keep")]
    for pos, xor in data.draw(st.lists(st.tuples(st.integers(0, max(len(raw) - 1, 0)), st.integers(1, 255)),
                                       max_size=6), label="flips"):
        if raw:
            raw[pos] ^= xor
    f = tmp_path / f"f_{which}"
    f.write_bytes(bytes(raw))
    out = tmp_path / f"b_{which}"
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        try:
            import_log(f, out, decimal="," if which == "csv" else ".")
        except BagError as err:
            assert str(err) and "\n" not in str(err)
            assert not out.exists()
        else:
            assert (out / "metadata.yaml").is_file()
    # a library's warning would be a line on the CLI's stderr besides its one error line
    assert not [w for w in seen if "site-packages" in w.filename], [str(w.message) for w in seen]
    shutil.rmtree(out, ignore_errors=True)
