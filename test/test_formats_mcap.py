"""Our MCAP files carry what rosbag2's own MCAP writer adds: each channel's
``topic_type_hash`` and a closing ``rosbag2`` metadata record (``serialized_metadata``,
``ROS_DISTRO``), so a bare ``.mcap`` read by rosbag2 keeps the type hashes; read back with the
``mcap`` library, not our reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from drill_twin.io.bags import write_float_mcap
from drill_twin.io.mcapwrite import BagDirWriter, msgdef_for
from drill_twin.io.units import topic_units


def _records(path: Path) -> tuple[dict[str, dict[str, str]], list]:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        r = make_reader(fh)
        chans = {c.topic: dict(c.metadata) for c in r.get_summary().channels.values()}
        meta = [(m.name, dict(m.metadata)) for m in r.iter_metadata()]
    return chans, meta


def _check(path: Path, topics: dict[str, str], counts: dict[str, int]) -> dict:
    chans, meta = _records(path)
    assert set(chans) == set(topics)
    for t, msgtype in topics.items():
        assert chans[t]["topic_type_hash"] == msgdef_for(msgtype)[1]
        assert chans[t]["topic_type_hash"].startswith("RIHS01_") and "offered_qos_profiles" in chans[t]
    rec = [m for name, m in meta if name == "rosbag2"]
    assert len(rec) == 1 and rec[0]["ROS_DISTRO"] == "kilted"
    info = yaml.safe_load(rec[0]["serialized_metadata"])
    assert "rosbag2_bagfile_information" not in info  # rosbag2 stores the mapping itself
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "kilted"
    assert info["relative_file_paths"] == [path.name]
    got = {e["topic_metadata"]["name"]: e for e in info["topics_with_message_count"]}
    for t, msgtype in topics.items():
        assert got[t]["topic_metadata"]["type_description_hash"] == chans[t]["topic_type_hash"]
        assert got[t]["topic_metadata"]["type"] == msgtype and got[t]["message_count"] == counts[t]
    assert info["message_count"] == sum(counts.values())
    return info


def test_bare_mcap_has_type_hashes_and_the_rosbag2_record(tmp_path: Path) -> None:
    t = 1_000_000_000 + np.arange(30, dtype=np.int64) * 20_000_000
    out = write_float_mcap(tmp_path / "x.mcap", {"dmm/tob": (t, np.arange(30.0)), "dmm/wob": (t[:10], np.ones(10))},
                           custom_data={"unit:/dmm/tob": "kN.m"})
    info = _check(out, {"/dmm/tob": "std_msgs/msg/Float64", "/dmm/wob": "std_msgs/msg/Float64"},
                  {"/dmm/tob": 30, "/dmm/wob": 10})
    assert info["starting_time"]["nanoseconds_since_epoch"] == 1_000_000_000
    assert info["duration"]["nanoseconds"] == 29 * 20_000_000
    assert topic_units(out) == {"/dmm/tob": "kN.m"}


@pytest.mark.parametrize("msgtype", ["std_msgs/msg/Float64", "std_msgs/msg/Float32"])
def test_recorder_bag_directory_mcap_matches_its_metadata_yaml(tmp_path: Path, msgtype: str) -> None:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    cls = store.types[msgtype]
    w = BagDirWriter(tmp_path / "bag")
    cid = w.add_topic("/top_drive/speed", msgtype)
    for k in range(5):
        w.write(cid, 10 + k, store.serialize_cdr(cls(data=float(k)), msgtype))
    bag = w.close()
    info = _check(w.mcap_path, {"/top_drive/speed": msgtype}, {"/top_drive/speed": 5})
    on_disk = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert on_disk == info  # one description, in the file and beside it
