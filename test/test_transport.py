"""ros.transport: the DDS transport's defaults (the packaged Fast DDS profile), and a user's own wins."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from drill_twin.ros.transport import HEARTBEAT_PERIOD_S, PROFILE, use_twin_profile

NS = {"f": "http://www.eprosima.com"}


def test_the_profile_sets_the_default_writers_heartbeat_and_nothing_else():
    root = ET.parse(PROFILE).getroot()
    writers = root.findall("f:profiles/f:data_writer", NS)
    assert len(writers) == 1 and writers[0].get("is_default_profile") == "true"
    assert [c.tag.split("}")[1] for c in root.find("f:profiles", NS)] == ["data_writer"]
    times = writers[0].find("f:times", NS)
    assert [c.tag.split("}")[1] for c in times] == ["heartbeat_period"]
    hb = times.find("f:heartbeat_period", NS)
    assert int(hb.find("f:sec", NS).text) + int(hb.find("f:nanosec", NS).text) * 1e-9 == HEARTBEAT_PERIOD_S


def test_set_when_the_user_has_no_profile(tmp_path):
    env: dict[str, str] = {"FASTDDS_DEFAULT_PROFILES_FILE": ""}  # set but empty: none
    assert use_twin_profile(env, cwd=tmp_path) == str(PROFILE)
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(PROFILE)


@pytest.mark.parametrize("var", ["FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE"])
def test_a_users_profile_file_wins(tmp_path, var):
    env = {var: "/etc/my_profile.xml"}
    assert use_twin_profile(env, cwd=tmp_path) is None
    assert env == {var: "/etc/my_profile.xml"}


@pytest.mark.parametrize("name", ["DEFAULT_FASTDDS_PROFILES.xml", "DEFAULT_FASTRTPS_PROFILES.xml"])
def test_a_default_profile_in_the_working_directory_wins(tmp_path, name):
    (tmp_path / name).write_text("<dds/>")
    env: dict[str, str] = {}
    assert use_twin_profile(env, cwd=tmp_path) is None and env == {}
