"""`play` to a subscriber of only some topics: with ``--wait-for`` that subscriber gets its
topics from the first message however long discovery takes, and the player says what went out
to no one."""

from __future__ import annotations

import uuid
from pathlib import Path

import numpy as np
import pytest

from drill_twin.io import write_float_bag
from rosutil import NodeProcess, RosProbe

pytestmark = pytest.mark.ros
T0_NS = 1_600_000_000_000_000_000


def test_a_reader_of_some_topics_gets_them_all_and_the_rest_is_reported(tmp_path: Path) -> None:
    n = 60
    t = T0_NS + np.round(np.arange(n) * 1e9 / 50.0).astype(np.int64)
    bag = write_float_bag(tmp_path / "two", {"dmm/bit_speed": (t, 1.0 + np.arange(n)),
                                             "dmm/tob": (t, 2.0 + np.arange(n))})
    ns = f"/t{uuid.uuid4().hex[:10]}"
    with RosProbe("play_probe_partial") as probe:
        got = probe.collect(f"{ns}/dmm/bit_speed")  # nobody reads dmm/tob
        with NodeProcess("drill_twin.ros.player_node", name="player",
                         args=[str(bag), "--wait-for", "dmm/bit_speed", "--wait-s", "600", "--remap", f"dmm/bit_speed:={ns}/dmm/bit_speed",
                               "--remap", f"dmm/tob:={ns}/dmm/tob"]) as player:
            probe.spin_until(lambda: len(got) >= n, 30, "every bit-speed sample", procs=[player])
            assert player.wait(30) == 0, player.output()
            out = player.output()
    np.testing.assert_array_equal(got.data, 1.0 + np.arange(n))  # from the first message on
    assert f"warning: {n} messages of {ns}/dmm/tob went out while it had no subscriber" in out
    assert "dmm/bit_speed went out" not in out


def test_wait_for_a_topic_that_is_not_played_is_one_error_line(tmp_path: Path, ros_env: dict[str, str]) -> None:
    import subprocess
    import sys

    t = T0_NS + np.arange(3) * 20_000_000
    bag = write_float_bag(tmp_path / "one", {"dmm/bit_speed": (t, np.arange(3.0))})
    r = subprocess.run([sys.executable, "-m", "drill_twin.ros.player_node", str(bag), "--wait-for", "dmm/tob"],
                       capture_output=True, text=True, timeout=120, env=ros_env)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: --wait-for dmm/tob: not a played topic"), r.stderr
