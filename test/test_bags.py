"""Bag I/O without ROS: every format the reader reads, bag info, errors, damage and repair.

Real files written by real libraries (rosbags' rosbag2 and rosbag1 Writers, the mcap
library), read back by drill_twin and, for compatibility, by rosbags' AnyReader and by
the mcap library with the mcap_ros2 decoder.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drill_twin.cli import main as cli_main
from drill_twin.errors import BagError
from drill_twin.io import bag_info, read_float_series, repair_bag, write_float_bag, write_float_bag1, write_float_mcap
from drill_twin.io.bags import format_info, read_raw
from drill_twin.io.mcapwrite import BagDirWriter
from drill_twin.io.numeric import encode_scalar_only

T0_NS = 1_700_000_000_000_000_000


def _series(n: int = 250, rate_hz: float = 50.0, seed: int = 0) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    t = T0_NS + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)
    return {
        "dmm/bit_speed": (t, 12.0 + rng.normal(0.0, 3.0, n)),
        "dmm/tob": (t + 1, rng.normal(5e3, 1e3, n)),
        "dmm/wob": (t[: n // 2], np.full(n // 2, 245e3)),
    }


WRITERS = {
    "rosbag2-mcap": lambda out, s, mt: write_float_bag(out, s, storage="mcap", msgtype=mt),
    "rosbag2-sqlite3": lambda out, s, mt: write_float_bag(out, s, storage="sqlite3", msgtype=mt),
    "bare-mcap": lambda out, s, mt: write_float_mcap(out.with_suffix(".mcap"), s, msgtype=mt),
    "bare-mcap-zstd": lambda out, s, mt: write_float_mcap(out.with_suffix(".mcap"), s, msgtype=mt, compression="zstd"),
    "ros1": lambda out, s, mt: write_float_bag1(out.with_suffix(".bag"), s, msgtype=mt),
}


@pytest.mark.parametrize("fmt", sorted(WRITERS))
@pytest.mark.parametrize("msgtype", ["std_msgs/msg/Float64", "std_msgs/msg/Float32"])
def test_round_trip_every_format(tmp_path: Path, fmt: str, msgtype: str) -> None:
    s = _series()
    path = WRITERS[fmt](tmp_path / "log", s, msgtype)
    got = read_float_series(path, list(s))
    assert set(got) == set(s)
    for name, (t, v) in s.items():
        fs = got[name]
        assert fs.topic == "/" + name and fs.msgtype == msgtype
        np.testing.assert_array_equal(fs.t_ns, t)
        if msgtype.endswith("Float64"):
            np.testing.assert_array_equal(fs.values, v)
        else:
            np.testing.assert_array_equal(fs.values, v.astype(np.float32).astype(np.float64))
    info = bag_info(path)
    assert info.message_count == sum(len(t) for t, _ in s.values())
    bs = info.topic("dmm/bit_speed")
    assert bs.count == 250 and bs.rate_hz == pytest.approx(50.0, rel=1e-6)
    assert info.duration_s == pytest.approx(249 / 50.0 + 1e-9, abs=1e-6)
    assert info.damage is None


def test_read_all_numeric_topics_and_raw_order(tmp_path: Path) -> None:
    s = _series(n=20)
    path = write_float_bag(tmp_path / "b", s)
    got = read_float_series(path)
    assert set(got) == {"/dmm/bit_speed", "/dmm/tob", "/dmm/wob"}
    raw = read_raw(path)
    assert len(raw) == 50 and np.all(np.diff(raw.t_ns) >= 0)


def test_fast_cdr_equals_rosbags_serializer() -> None:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    floats = np.array([0.0, -1.5, 3.25e5, np.pi])
    ints = np.array([0, 7, 200, 255])
    for msgtype, prim, vals, conv in [("std_msgs/msg/Float64", "float64", floats, float),
                                      ("std_msgs/msg/Float32", "float32", floats, float),
                                      ("std_msgs/msg/Int32", "int32", ints, int),
                                      ("std_msgs/msg/UInt8", "uint8", ints, int)]:
        ours = encode_scalar_only(vals, prim)
        cls = store.types[msgtype]
        ref = [bytes(store.serialize_cdr(cls(data=conv(v)), msgtype)) for v in vals]
        assert ours == ref, msgtype


def test_our_mcap_bags_open_in_rosbags_and_mcap_ros2(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    w = BagDirWriter(tmp_path / "rec")
    cid = w.add_topic("/dmm/tob", "std_msgs/msg/Float64")
    raws = encode_scalar_only(np.arange(30.0), "float64")
    for i, r in enumerate(raws):
        w.write(cid, T0_NS + i * 20_000_000, r)
        if i % 7 == 0:
            w.flush()
    bag = w.close()
    with AnyReader([bag]) as reader:
        assert reader.message_count == 30
        vals = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages(connections=reader.connections)]
    assert vals == list(np.arange(30.0))
    with open(bag / "rec_0.mcap", "rb") as fh:
        dec = [m.data for _, _, _, m in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert dec == vals
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap" and meta["message_count"] == 30
    assert meta["topics_with_message_count"][0]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")


def test_namespaced_topic_matching(tmp_path: Path) -> None:
    t = np.arange(5, dtype=np.int64)
    path = write_float_bag(tmp_path / "b", {"rig1/dmm/tob": (t, t * 1.0), "rig2/dmm/tob": (t, t * 2.0),
                                            "rig1/dmm/wob": (t, t * 3.0)})
    assert read_float_series(path, ["dmm/wob"])["dmm/wob"].topic == "/rig1/dmm/wob"
    assert read_float_series(path, ["/rig2/dmm/tob"])["/rig2/dmm/tob"].values[1] == 2.0
    with pytest.raises(BagError, match="ambiguous.*rig1/dmm/tob.*rig2/dmm/tob"):
        read_float_series(path, ["dmm/tob"])
    with pytest.raises(BagError, match="not in"):
        read_float_series(path, ["/dmm/wob"])  # absolute names are not suffix-matched


def test_generic_type_with_numeric_data_field(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    store.register(get_types_from_msg("std_msgs/Header header\nfloat32 data\nstring unit\n", "rig_msgs/msg/Sample"))
    cls = store.types["rig_msgs/msg/Sample"]
    hdr = store.types["std_msgs/msg/Header"]
    stamp = store.types["builtin_interfaces/msg/Time"]
    with Writer(tmp_path / "b", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/rig/rpm", "rig_msgs/msg/Sample", typestore=store)
        for i in range(10):
            msg = cls(header=hdr(stamp=stamp(sec=i, nanosec=0), frame_id="x"), data=float(i) * 1.5, unit="rpm")
            w.write(c, T0_NS + i, store.serialize_cdr(msg, "rig_msgs/msg/Sample"))
    fs = read_float_series(tmp_path / "b", ["rig/rpm"])["rig/rpm"]
    np.testing.assert_array_equal(fs.values, np.arange(10) * 1.5)
    assert fs.msgtype == "rig_msgs/msg/Sample"


# --------------------------------------------------------------------------- errors
def _string_bag(out: Path) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/note", "std_msgs/msg/String", typestore=store)
        w.write(c, 1, store.serialize_cdr(store.types["std_msgs/msg/String"](data="hello"), "std_msgs/msg/String"))
        c2 = w.add_connection("/dmm/tob", "std_msgs/msg/Float64", typestore=store)
        w.write(c2, 2, encode_scalar_only(np.array([1.0]), "float64")[0])
    return out


def _empty_bag(out: Path) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.add_connection("/dmm/tob", "std_msgs/msg/Float64", typestore=get_typestore(Stores.ROS2_KILTED))
    return out


@pytest.mark.parametrize(
    ("make", "topics", "pattern"),
    [
        (lambda d: d / "missing", None, r"no such bag: .*missing"),
        (lambda d: (d / "notes.txt").write_text("just text\n") and d / "notes.txt", None, r"not a bag: .*notes\.txt"),
        (lambda d: (d / "zero.mcap").write_bytes(b"") or d / "zero.mcap", None, r"empty file"),
        (lambda d: (d / "dir").mkdir() or d / "dir", None, r"no metadata\.yaml and no \.mcap"),
        (lambda d: _empty_bag(d / "e"), None, r"empty bag: .* holds no messages .*/dmm/tob \(std_msgs/msg/Float64, 0 msgs\)"),
        (lambda d: _string_bag(d / "s"), ["dmm/bit_speed"],
         r"topic 'dmm/bit_speed' not in .*; the bag has: /dmm/tob \(std_msgs/msg/Float64, 1 msgs\), "
         r"/note \(std_msgs/msg/String, 1 msgs\)"),
        (lambda d: _string_bag(d / "s"), ["note"],
         r"topic /note .* has type std_msgs/msg/String, which has no numeric 'data' field.*numeric topics in this "
         r"bag: /dmm/tob"),
    ],
    ids=["missing", "not-a-bag", "empty-file", "empty-dir", "empty-bag", "topic-absent", "wrong-type"],
)
def test_bad_input_is_one_bag_error(tmp_path: Path, make, topics, pattern: str, capsys: pytest.CaptureFixture[str]) -> None:
    path = make(tmp_path)
    with pytest.raises(BagError, match=pattern):
        read_float_series(path, topics)
    # the CLI: one line, exit 2 (in process: the same main as the console script)
    if topics is None:
        info_ok = Path(path).name == "e"  # bag info of an empty bag is not an error: it says 0 messages
        assert cli_main(["bag", "info", str(path)]) == (0 if info_ok else 2)
        err = capsys.readouterr().err
        if not info_ok:
            assert err.count("\n") == 1 and err.startswith("error: ")


def test_cli_error_has_no_traceback(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("drill-twin")
    r = subprocess.run([str(exe), "bag", "info", str(tmp_path / "nope")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("error: no such bag") and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_cli_info_prints_topics(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_float_bag(tmp_path / "b", _series(n=101))
    assert cli_main(["bag", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "rosbag2/mcap" in out and "/dmm/bit_speed" in out and "50.000 Hz" in out and "101 msgs" in out
    assert cli_main(["bag", "info", "--json", str(path)]) == 0
    import json

    doc = json.loads(capsys.readouterr().out)
    assert {t["name"]: t["count"] for t in doc["topics"]} == {"/dmm/bit_speed": 101, "/dmm/tob": 101, "/dmm/wob": 50}


# --------------------------------------------------------------------------- damage and repair
def _crashed_recording(tmp_path: Path, n: int = 400, flush_every: int = 50) -> tuple[Path, int]:
    """A recording as kill -9 leaves it: flushed chunks, no summary/footer, no metadata.yaml.

    Returns the bag and the number of messages flushed (what must survive).
    """
    w = BagDirWriter(tmp_path / "live")
    cid = w.add_topic("/dmm/bit_speed", "std_msgs/msg/Float64")
    raws = encode_scalar_only(np.arange(float(n)), "float64")
    flushed = 0
    for i in range(n):
        w.write(cid, T0_NS + i * 20_000_000, raws[i])
        if (i + 1) % flush_every == 0:
            w.flush()
            flushed = i + 1
    # the process dies here: copy the directory as the OS has it (no close, no metadata.yaml)
    crashed = tmp_path / "crashed"
    shutil.copytree(tmp_path / "live", crashed)
    return crashed, flushed


def test_killed_recording_is_read_and_repaired(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rosbags.highlevel import AnyReader

    bag, flushed = _crashed_recording(tmp_path, n=430)
    assert not (bag / "metadata.yaml").exists()
    fs = read_float_series(bag, ["dmm/bit_speed"])["dmm/bit_speed"]
    np.testing.assert_array_equal(fs.values, np.arange(float(flushed)))
    info = bag_info(bag)
    assert info.message_count == flushed and "metadata.yaml missing" in (info.damage or "")
    assert "Damage:" in format_info(info)
    assert cli_main(["bag", "repair", str(bag)]) == 0
    assert "wrote metadata.yaml" in capsys.readouterr().out
    assert (bag / "metadata.yaml").exists() and (bag / "live_0.mcap.damaged").exists()
    assert bag_info(bag).damage is None
    with AnyReader([bag]) as reader:  # an independent reader accepts the repaired bag
        assert reader.message_count == flushed
    assert repair_bag(bag).actions == ("nothing to repair: the bag is intact",)


@pytest.mark.parametrize("cut", [1, 7, 100, 1000, 3000])
def test_truncated_mcap_reads_up_to_the_damage(tmp_path: Path, cut: int) -> None:
    s = {"dmm/tob": (T0_NS + np.arange(2000, dtype=np.int64) * 10_000_000, np.arange(2000.0))}
    full = write_float_mcap(tmp_path / "full.mcap", s, chunk_size=4096)
    data = full.read_bytes()
    part = tmp_path / "part.mcap"
    part.write_bytes(data[: len(data) - cut])
    try:
        fs = read_float_series(part, ["dmm/tob"])["dmm/tob"]
    except BagError as err:  # only acceptable when nothing readable is left
        pytest.fail(f"a truncated file with complete chunks must be readable: {err}")
    n = len(fs)
    assert n > 0 and n <= 2000
    np.testing.assert_array_equal(fs.values, np.arange(float(n)))  # a clean prefix, nothing invented
    assert bag_info(part).damage is not None


def test_io_layer_imports_no_rclpy() -> None:
    code = ("import argparse, sys, drill_twin.io, drill_twin.io.bags, drill_twin.io.mcapwrite\n"
            "from drill_twin.cli import bag, play, record\n"
            "sub = argparse.ArgumentParser().add_subparsers()\n"
            "for m in (bag, play, record): m.register(sub)  # building the CLI must not start ROS\n"
            "sys.exit(1 if 'rclpy' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0


def test_repair_rebuilds_an_unreadable_metadata_yaml(tmp_path: Path) -> None:
    s = _series(n=30)
    bag = write_float_bag(tmp_path / "b", s)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [broken\n")
    with pytest.raises(BagError, match="not valid YAML"):
        read_float_series(bag, ["dmm/tob"])
    res = repair_bag(bag)
    assert any("metadata.yaml.bad" in a for a in res.actions) and (bag / "metadata.yaml.bad").exists()
    np.testing.assert_array_equal(read_float_series(bag, ["dmm/tob"])["dmm/tob"].values, s["dmm/tob"][1])
    assert res.info.message_count == 30 + 30 + 15 and res.info.damage is None


def _shape(x: object) -> object:
    """The structure of a YAML document: keys and value types, recursively."""
    if isinstance(x, dict):
        return {k: _shape(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_shape(x[0])] if x else []
    return type(x).__name__


def test_our_metadata_yaml_has_the_layout_rosbags_writes(tmp_path: Path) -> None:
    """metadata.yaml of the recorder's writer vs rosbags' Writer (whose files rosbag2 reads): same keys, same types."""
    import yaml

    t = np.arange(5, dtype=np.int64) + T0_NS
    ref = write_float_bag(tmp_path / "ref", {"dmm/tob": (t, t * 1.0)})
    w = BagDirWriter(tmp_path / "ours")
    cid = w.add_topic("/dmm/tob", "std_msgs/msg/Float64",
                      qos=[{"history": "keep_last", "depth": 100, "reliability": "reliable", "durability": "volatile",
                            "deadline": {"sec": 0, "nsec": 0}, "lifespan": {"sec": 0, "nsec": 0},
                            "liveliness": "automatic", "liveliness_lease_duration": {"sec": 0, "nsec": 0},
                            "avoid_ros_namespace_conventions": False}])
    for k, raw in enumerate(encode_scalar_only(np.arange(5.0), "float64")):
        w.write(cid, int(t[k]), raw)
    ours = w.close()
    a = yaml.safe_load((ref / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    b = yaml.safe_load((ours / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    a.pop("custom_data"), b.pop("custom_data")
    assert set(b) == set(a)
    assert _shape({k: v for k, v in b.items() if k != "topics_with_message_count"}) == \
        _shape({k: v for k, v in a.items() if k != "topics_with_message_count"})
    ta, tb = a["topics_with_message_count"][0], b["topics_with_message_count"][0]
    assert set(tb["topic_metadata"]) == set(ta["topic_metadata"])
    assert tb["topic_metadata"]["type_description_hash"] == ta["topic_metadata"]["type_description_hash"]
    assert tb["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    from rosbags.highlevel import AnyReader

    with AnyReader([ours]) as reader:  # rosbags parses our QoS and counts
        assert reader.connections[0].ext.offered_qos_profiles[0].depth == 100
        assert reader.message_count == 5


def test_csv_export_import_round_trip_is_exact(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s = _series(n=40)
    bag = write_float_bag(tmp_path / "b", s)
    assert cli_main(["bag", "export", str(bag), "--out", str(tmp_path / "log.csv")]) == 0
    header = (tmp_path / "log.csv").read_text().splitlines()[0]
    assert header == "t_ns,/dmm/bit_speed,/dmm/tob,/dmm/wob"
    assert cli_main(["bag", "import", str(tmp_path / "log.csv"), "--out", str(tmp_path / "back"),
                     "--time-unit", "ns"]) == 0
    back = read_float_series(tmp_path / "back", list(s))
    for name, (t, v) in s.items():
        np.testing.assert_array_equal(back[name].t_ns, t)
        np.testing.assert_array_equal(back[name].values, v)


@pytest.mark.parametrize(
    ("text", "args", "pattern"),
    [
        ("t_s,rig/rpm\n0.0,120\n0.02,12O\n", [], r"field\.csv:3: column 'rig/rpm': '12O' is not a number"),
        ("t_s,rig rpm\n0.0,120\n", [], r"column names 'rig rpm' are not valid ROS topic names"),
        ("t_s,rpm\n0.0,120\n", ["--time-column", "time"], r"no time column 'time'; the header is t_s, rpm"),
        ("t_s,rpm\n-1.0,120\n", [], r"before 0 \(give --t0-ns\)"),
        ("t_s,rpm\n", [], r"no samples"),
    ],
    ids=["not-a-number", "bad-name", "no-time-column", "negative-time", "header-only"],
)
def test_csv_import_errors_name_the_line(tmp_path: Path, text: str, args: list[str], pattern: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    import re

    (tmp_path / "field.csv").write_text(text)
    assert cli_main(["bag", "import", str(tmp_path / "field.csv"), "--out", str(tmp_path / "b"), *args]) == 2
    err = capsys.readouterr().err
    assert re.search(pattern, err) and err.count("\n") == 1
    assert not (tmp_path / "b").exists()  # nothing written half-way


def test_csv_import_relative_time_with_offset(tmp_path: Path) -> None:
    from drill_twin.io.csvlog import import_csv

    (tmp_path / "f.csv").write_text("time_ms,rig/rpm,rig/tob_knm\n0,120,5.5\n20,121,\n40,119.5,5.75\n")
    bag = import_csv(tmp_path / "f.csv", tmp_path / "b", time_unit="ms", t0_ns=T0_NS)
    got = read_float_series(bag, ["rig/rpm", "rig/tob_knm"])
    np.testing.assert_array_equal(got["rig/rpm"].t_ns, T0_NS + np.array([0, 20, 40]) * 1_000_000)
    np.testing.assert_array_equal(got["rig/tob_knm"].values, [5.5, 5.75])  # the empty cell is skipped


def test_raw_window_selects_a_time_span(tmp_path: Path) -> None:
    t = T0_NS + np.arange(100, dtype=np.int64) * 10_000_000  # 100 Hz, 0.99 s
    raw = read_raw(write_float_bag(tmp_path / "b", {"top_drive/speed": (t, np.arange(100.0))}))
    w = raw.window(0.25, 0.5)
    assert len(w) == 26 and int(w.t_ns[0] - t[0]) == 250_000_000 and int(w.t_ns[-1] - t[0]) == 500_000_000
    assert raw.window(None, None) is raw and len(raw.window(0.9)) == 10
    with pytest.raises(BagError, match=r"no messages from 2 s to 3 s \(the bag spans 0 to 0\.990 s\)"):
        raw.window(2.0, 3.0)
