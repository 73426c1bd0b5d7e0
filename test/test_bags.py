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
        ("t_s,[%]\n0.0,120\n", [], r"column name '\[%\]' gives no ROS topic name; give it one with --rename"),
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
    from drill_twin.io.fieldimport import import_csv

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


# --------------------------------------------------------------------------- bags from other tools
# rosbag2 writes a topic's QoS into metadata.yaml and into the .db3; the two texts differ in
# rosbag2's own test bags (talker 20 messages, convert_a 150, cdr_test 7), which rosbags'
# reader takes as different connections and reads nothing. These bags are built with the
# sqlite3 module in rosbag2's schemas of each era, their QoS texts differing the same way.
_QOS_DB = ("- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 2147483647\n"
           "    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n"
           "  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n"
           "  avoid_ros_namespace_conventions: false")
_QOS_META = _QOS_DB.replace("reliability: 1", "reliability: 2").replace("depth: 0", "depth: 10")

_SCHEMAS = {
    # Dashing/Eloquent (metadata version 3): no QoS column
    "v3": ["CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
           "serialization_format TEXT NOT NULL)"],
    # Foxy (version 4): QoS column
    "v4": ["CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
           "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL)"],
    # Humble (version 5/6): schema and metadata tables
    "v6": ["CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL)",
           "CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL)",
           "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
           "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL)"],
    # Jazzy/Kilted (version 9): type hashes and message definitions
    "v9": ["CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL)",
           "CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL)",
           "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
           "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL, type_description_hash TEXT NOT NULL)",
           "CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL, encoding TEXT NOT NULL, "
           "encoded_message_definition TEXT NOT NULL, type_description_hash TEXT NOT NULL)"],
}
_MESSAGES = ("CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, "
             "data BLOB NOT NULL)", "CREATE INDEX timestamp_idx ON messages (timestamp ASC)")


def _cdr(msgtype: str, k: int) -> bytes:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    if msgtype == "std_msgs/msg/String":
        return bytes(store.serialize_cdr(store.types[msgtype](data=f"Hello World: {k}"), msgtype))
    return encode_scalar_only(np.array([0.5 * k]), "float64")[0]


def _official_sqlite_bag(out: Path, era: str, topics: list[tuple[str, str, int]], *,
                         meta_counts: dict[str, int] | None = None, metadata: bool = True) -> Path:
    """A rosbag2 sqlite3 bag as rosbag2 of ``era`` writes it; metadata.yaml's QoS text differs from the .db3's."""
    import sqlite3

    import yaml

    out.mkdir()
    db = sqlite3.connect(out / f"{out.name}_0.db3")
    for sql in (*_SCHEMAS[era], *_MESSAGES):
        db.execute(sql)
    if era in ("v6", "v9"):
        db.execute("INSERT INTO schema VALUES (?, ?)", (3 if era == "v6" else 4, "humble" if era == "v6" else "kilted"))
    t0 = 1_585_866_235_112_411_371
    for tid, (name, msgtype, n) in enumerate(topics, start=1):
        row = [tid, name, msgtype, "cdr"] + ([_QOS_DB] if era != "v3" else []) + (["RIHS01_00"] if era == "v9" else [])
        db.execute(f"INSERT INTO topics VALUES ({','.join('?' * len(row))})", row)
        if era == "v9":
            db.execute("INSERT INTO message_definitions (topic_type, encoding, encoded_message_definition, "
                       "type_description_hash) VALUES (?, 'ros2msg', ?, 'RIHS01_00')",
                       (msgtype, "string data" if msgtype.endswith("String") else "float64 data"))
        for k in range(n):
            db.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)",
                       (tid, t0 + k * 100_000_000 + tid, _cdr(msgtype, k)))
    db.commit()
    db.close()
    if metadata:
        counts = {name: n for name, _, n in topics} | (meta_counts or {})
        info = {"version": {"v3": 3, "v4": 4, "v6": 6, "v9": 9}[era], "storage_identifier": "sqlite3",
                "relative_file_paths": [f"{out.name}_0.db3"], "duration": {"nanoseconds": 1},
                "starting_time": {"nanoseconds_since_epoch": t0}, "message_count": sum(counts.values()),
                "topics_with_message_count": [
                    {"topic_metadata": {"name": name, "type": msgtype, "serialization_format": "cdr",
                                        **({"offered_qos_profiles": _QOS_META} if era != "v3" else {})},
                     "message_count": counts[name]} for name, msgtype, _ in topics],
                "compression_format": "", "compression_mode": ""}
        (out / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}))
    return out


OFFICIAL = {
    "talker": ("v4", [("/topic", "std_msgs/msg/String", 10), ("/dmm/tob", "std_msgs/msg/Float64", 10)], 20),
    "convert_a": ("v6", [("/a_empty", "std_msgs/msg/Float64", 50), ("/a_basic", "std_msgs/msg/Float64", 100)], 150),
    "cdr_test": ("v3", [("/test_topic", "std_msgs/msg/String", 3), ("/array_topic", "std_msgs/msg/Float64", 4)], 7),
    "kilted": ("v9", [("/dmm/bit_speed", "std_msgs/msg/Float64", 12)], 12),
}


@pytest.mark.parametrize("name", sorted(OFFICIAL))
def test_official_sqlite3_bags_read_every_message(tmp_path: Path, name: str) -> None:
    era, topics, total = OFFICIAL[name]
    bag = _official_sqlite_bag(tmp_path / name, era, topics)
    if era != "v3":  # the reproduction: rosbags matches topics by QoS text too and reads none
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as r:
            assert sum(1 for _ in r.messages(connections=r.connections)) == 0
    info = bag_info(bag)
    assert info.format == "rosbag2/sqlite3" and info.message_count == total and info.warnings == ()
    assert {t.name: t.count for t in info.topics} == {n: k for n, _, k in topics}
    assert len(read_raw(bag)) == total
    for topic, msgtype, n in topics:
        if msgtype.endswith("Float64"):
            s = read_float_series(bag, [topic])[topic]
            np.testing.assert_array_equal(s.values, 0.5 * np.arange(n))
    raw = read_raw(bag, ["/topic"]) if name == "talker" else None
    if raw is not None:
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_KILTED)
        assert store.deserialize_cdr(raw.data[3], "std_msgs/msg/String").data == "Hello World: 3"
        assert raw.topics[0].qos and raw.topics[0].qos[0]["reliability"] == 1  # the .db3's QoS, for the player


def test_sqlite3_count_disagreeing_with_metadata_is_a_warning(tmp_path: Path, capsys) -> None:
    bag = _official_sqlite_bag(tmp_path / "talker", "v4", OFFICIAL["talker"][1], meta_counts={"/topic": 12})
    info = bag_info(bag)
    assert info.message_count == 20
    assert info.warnings == ("metadata.yaml counts 12 messages on /topic, the storage holds 10",)
    assert cli_main(["bag", "info", str(bag)]) == 0
    cap = capsys.readouterr()
    assert "Messages:     20" in cap.out
    assert "warning: metadata.yaml counts 12 messages on /topic, the storage holds 10" in cap.err.splitlines()


@pytest.mark.parametrize("how", ["file", "directory"])
def test_bare_db3_reads(tmp_path: Path, how: str) -> None:
    bag = _official_sqlite_bag(tmp_path / "talker", "v4", OFFICIAL["talker"][1], metadata=False)
    path = next(bag.glob("*.db3")) if how == "file" else bag
    info = bag_info(path)
    assert info.format == "rosbag2/sqlite3" and info.message_count == 20
    np.testing.assert_array_equal(read_float_series(path, ["dmm/tob"])["dmm/tob"].values, 0.5 * np.arange(10))


def test_export_keeps_messages_that_share_a_time_stamp(tmp_path: Path) -> None:
    """A topic faster than /clock: several messages per stamp. Every one is a row of the CSV."""
    t = T0_NS + np.repeat(np.arange(100, dtype=np.int64) * 10_000_000, 10)  # 1000 messages, 100 stamps
    v = np.arange(1000.0)
    bag = write_float_bag(tmp_path / "b", {"dmm/tob": (t, v), "dmm/wob": (t[::10], v[::10])})
    csvf = tmp_path / "x.csv"
    assert cli_main(["bag", "export", str(bag), "--out", str(csvf)]) == 0
    lines = csvf.read_text().splitlines()
    assert len(lines) == 1 + 1000
    back = cli_main(["bag", "import", str(csvf), "--out", str(tmp_path / "c"), "--time-unit", "ns"])
    assert back == 0
    got = read_float_series(tmp_path / "c", ["dmm/tob", "dmm/wob"])
    np.testing.assert_array_equal(got["dmm/tob"].values, v)
    np.testing.assert_array_equal(got["dmm/tob"].t_ns, t)
    np.testing.assert_array_equal(got["dmm/wob"].values, v[::10])


def _mcap_chunks(path: Path) -> list:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return sorted(make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)


@pytest.mark.parametrize("compression", ["none", "zstd"])
@pytest.mark.parametrize("where", ["payload", "length"])
def test_flipped_byte_in_one_chunk_loses_only_that_chunk(tmp_path: Path, compression: str, where: str,
                                                         capsys) -> None:
    n = 1600
    t = T0_NS + np.arange(n, dtype=np.int64) * 20_000_000
    good = write_float_mcap(tmp_path / "good.mcap", {"dmm/tob": (t, np.arange(n, dtype=float))},
                            compression=compression, chunk_size=1500)
    chunks = _mcap_chunks(good)
    assert len(chunks) >= 35
    c5 = chunks[4]
    data = bytearray(good.read_bytes())
    data[c5.chunk_start_offset + (c5.chunk_length - 40 if where == "payload" else 3)] ^= 0x10
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    s = read_float_series(bad, ["dmm/tob"])["dmm/tob"]
    lost = (t >= c5.message_start_time) & (t <= c5.message_end_time)
    assert 0 < lost.sum() < n / 10
    np.testing.assert_array_equal(s.t_ns, t[~lost])  # every other chunk, the 29 after it included
    info = bag_info(bad)
    assert info.damage is not None and "chunk index" in info.damage and f"{lost.sum()} lost" in info.damage
    assert "no footer" not in info.damage and "footer and summary intact" in info.damage
    before = bad.read_bytes()
    res = repair_bag(bad)
    assert bad.read_bytes() == before and not (tmp_path / "bad.mcap.damaged").exists()  # the loss is not written
    assert any(a.startswith("left bad.mcap as it is") for a in res.actions)


def _hand_mcap(path: Path, chunks: list[bytes], encoding: str = "cdr", compression: str = "zstd") -> None:
    """An MCAP file written record by record (the mcap library's record classes)."""
    import zlib

    from mcap.data_stream import RecordBuilder
    from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Schema

    text, _ = __import__("drill_twin.io.mcapwrite", fromlist=["msgdef_for"]).msgdef_for("std_msgs/msg/Float64")
    b = RecordBuilder()
    Header(profile="ros2", library="test").write(b)
    Schema(id=1, name="std_msgs/msg/Float64", encoding="ros2msg", data=text.encode()).write(b)
    Channel(id=1, topic="/dmm/tob", message_encoding=encoding, metadata={}, schema_id=1).write(b)
    for inner in chunks:
        import zstandard

        half = len(inner) // 2  # two zstd frames, as a streaming compressor may emit them
        comp = (zstandard.ZstdCompressor().compress(inner[:half]) + zstandard.ZstdCompressor().compress(inner[half:])
                if compression == "zstd" else inner)
        Chunk(compression=compression if compression == "zstd" else "", data=comp, message_start_time=0,
              message_end_time=0, uncompressed_crc=zlib.crc32(inner), uncompressed_size=len(inner)).write(b)
    DataEnd(data_section_crc=0).write(b)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(b)
    path.write_bytes(b"\x89MCAP0\r\n" + b.end() + b"\x89MCAP0\r\n")


def _messages(values: list[float], t0: int) -> bytes:
    from mcap.data_stream import RecordBuilder
    from mcap.records import Message

    b = RecordBuilder()
    for k, v in enumerate(values):
        Message(channel_id=1, log_time=t0 + k, data=encode_scalar_only(np.array([v]), "float64")[0],
                publish_time=t0 + k, sequence=k).write(b)
    return b.end()


def test_zstd_chunk_of_two_frames_reads_fully(tmp_path: Path) -> None:
    f = tmp_path / "two.mcap"
    _hand_mcap(f, [_messages([float(k) for k in range(40)], T0_NS), _messages([100.0, 101.0], T0_NS + 100)])
    s = read_float_series(f, ["dmm/tob"])["dmm/tob"]
    np.testing.assert_array_equal(s.values, [*range(40), 100.0, 101.0])
    assert bag_info(f).damage is None


def test_unknown_message_encoding_is_an_error(tmp_path: Path) -> None:
    f = tmp_path / "json.mcap"
    _hand_mcap(f, [_messages([1.0, 2.0], T0_NS)], encoding="json", compression="none")
    info = bag_info(f)
    assert info.message_count == 2 and not info.topic("dmm/tob").numeric
    with pytest.raises(BagError, match="message encoding 'json', which is not CDR"):
        read_float_series(f, ["dmm/tob"])
    with pytest.raises(BagError, match="message encoding 'json'"):
        read_raw(f)
    with pytest.raises(BagError, match="no topic with a numeric 'data' field"):
        read_float_series(f)


def test_writer_puts_records_in_time_order_across_topics(tmp_path: Path) -> None:
    """The recorder's pattern: /clock written at once, a message held for its /clock written
    after it with an earlier stamp, flushes in between. The file must be in log-time order
    (the mcap library's reader in file order), with nothing late."""
    from mcap.reader import make_reader

    w = BagDirWriter(tmp_path / "rec")
    a = w.add_topic("/clock_like", "std_msgs/msg/Float64")
    b = w.add_topic("/dmm/tob", "std_msgs/msg/Float64")
    raw = encode_scalar_only(np.array([1.0]), "float64")[0]
    for k in range(100):
        w.write(a, 1000 * (k + 1), raw)  # the clock k+1 arrives
        w.write(b, 1000 * k + 500, raw)  # then the message stamped by clock k
        if k % 10 == 9:
            w.flush(hold_from_ns=1000 * (k + 1))  # what may still come is stamped >= the latest clock
            assert w._mcap.held >= 1
    w.close()
    with open(w.mcap_path, "rb") as fh:
        times = [m.log_time for _s, _c, m in make_reader(fh).iter_messages(log_time_order=False)]
    assert len(times) == 200 and times == sorted(times)
    assert w.late == 0
    info = bag_info(tmp_path / "rec")
    assert info.message_count == 200 and info.damage is None


def test_writer_counts_a_message_too_late_to_place(tmp_path: Path) -> None:
    w = BagDirWriter(tmp_path / "rec")
    a = w.add_topic("/dmm/tob", "std_msgs/msg/Float64")
    raw = encode_scalar_only(np.array([1.0]), "float64")[0]
    w.write(a, 2000, raw)
    w.flush()
    w.write(a, 1000, raw)
    w.close()
    assert w.late == 1 and bag_info(tmp_path / "rec").message_count == 2


def test_recorded_twin_bag_is_in_time_order_across_topics(tmp_path: Path, ros_env) -> None:
    """The real recorder behind `up --record` (lock-step, sim-time stamps, several topics at
    100 Hz and 50 Hz, /clock): the file, read in file order by the mcap library, is in
    log-time order."""
    from mcap.reader import make_reader

    out = tmp_path / "rec"
    r = subprocess.run([sys.executable, "-m", "drill_twin", "up", "--duration", "3", "--record", str(out)],
                       env=ros_env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    f = next(out.glob("*.mcap"))
    with open(f, "rb") as fh:
        rows = [(c.topic, m.log_time) for _s, c, m in make_reader(fh).iter_messages(log_time_order=False)]
    times = [t for _, t in rows]
    assert len({topic for topic, _ in rows}) >= 4 and len(rows) > 900
    assert [k for k in range(1, len(times)) if times[k] < times[k - 1]] == []
    # and nothing is lost on the way (states 0..300 at 100 Hz, DMM every second state)
    counts = {t: sum(1 for topic, _ in rows if topic == t) for t in ("/clock", "/dmm/bit_speed", "/dmm/tob",
                                                                       "/top_drive/torque")}
    assert counts == {"/clock": 301, "/dmm/bit_speed": 151, "/dmm/tob": 151, "/top_drive/torque": 301}, counts


def test_the_recorders_default_topics_are_the_twins_topic_contract() -> None:
    """Every output of the plant, the plant's command input in either top-drive mode (torque_cmd, or
    speed_ref with top_drive_mode: speed), /clock and /diagnostics; each of a known type, so subscribed at
    once (``up --record`` waits for the recorder's readers of all but the last two before the plant starts)."""
    from drill_twin import topics as T
    from drill_twin.cli.up import RECORDED
    from drill_twin.ros.recorder_node import DEFAULT_TOPICS, KNOWN_TYPES

    assert set(DEFAULT_TOPICS) == {T.BIT_SPEED, T.TOB, T.WOB, T.TOP_SPEED, T.TOP_TORQUE, T.TORQUE_CMD, T.SPEED_REF,
                                   T.CLOCK, T.DIAGNOSTICS}
    assert set(RECORDED) == set(DEFAULT_TOPICS) - {T.CLOCK, T.DIAGNOSTICS}
    assert {t: KNOWN_TYPES[t] for t in RECORDED} == {t: T.FLOAT64 for t in RECORDED}


@pytest.mark.parametrize("fmt", ["rosbag2/mcap", "rosbag2/sqlite3", "mcap", "ros1"])
def test_writer_table_round_trips_through_the_reader_table(tmp_path: Path, fmt: str) -> None:
    """Each of io.WRITERS writes what the reader table finds as that very format, values unchanged."""
    from drill_twin.io.bagformats import READERS, locate
    from drill_twin.io.bags import WRITERS, read_float_series, write_series

    assert set(WRITERS) <= set(READERS)
    t = np.arange(5, dtype=np.int64) * 10_000_000 + 1_000
    series = {"top_drive/speed": (t, np.array([1.0, 2.5, -3.0, 1e-300, 4.0])), "dmm/wob": (t[:3], np.ones(3))}
    out = tmp_path / {"mcap": "x.mcap", "ros1": "x.bag"}.get(fmt, "x")
    assert write_series(out, series, fmt) == out
    assert locate(out).kind == fmt
    got = read_float_series(out, ["top_drive/speed", "dmm/wob"])
    for name, (tt, vv) in series.items():
        np.testing.assert_array_equal(got[name].t_ns, tt)
        np.testing.assert_array_equal(got[name].values, vv)
    with pytest.raises(BagError, match="unknown bag format"):
        write_series(tmp_path / "y", series, "hdf5")
