"""The player as a real process over real DDS: timing, values, --remap, --clock, --loop,
ROS 1 logs, and a field log driving the real controller_node."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drill_twin.cli import main as cli_main
from drill_twin.io import write_float_bag, write_float_bag1
from rosutil import NodeProcess, RosProbe, start_controller

pytestmark = pytest.mark.ros
T0_NS = 1_600_000_000_000_000_000


def _ns() -> str:
    """A namespace of its own per test: other graphs on the same ROS domain cannot interfere."""
    import uuid

    return f"/t{uuid.uuid4().hex[:10]}"


def _speed_log(n: int, rate_hz: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    t = T0_NS + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)
    return {"top_drive/speed": (t, 12.0 + 0.01 * np.arange(n))}


def test_play_keeps_values_order_and_timing_with_remap_and_clock(tmp_path: Path) -> None:
    from rosgraph_msgs.msg import Clock

    log = _speed_log(100, 50.0)
    bag = write_float_bag(tmp_path / "field", log)
    ns = _ns()
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    with RosProbe("play_probe_a") as probe:
        got = probe.collect(f"{ns}/field/speed")
        clock = probe.collect("/clock", Clock)
        # the player's own publication times (the writer's source timestamps): its pacing, whatever
        # the delivery does (CI once delivered the first samples 0.3 s late, in a burst with the next)
        src: list[int] = []
        probe.node.create_subscription(Float64, f"{ns}/field/speed",
                                       lambda m, info: src.append(int(info["source_timestamp"])),
                                       QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE))
        with NodeProcess("drill_twin.ros.player_node", name="player",
                         args=[str(bag), "--rate", "2", "--remap", f"top_drive/speed:={ns}/field/speed", "--clock",
                               "--wait-s", "300"]) as player:
            probe.spin_until(lambda: len(got) >= 100 and len(clock) >= 100 and len(src) >= 100, 60,
                             "100 played samples and clocks", procs=[player])
            assert player.wait(30) == 0, player.output()
            assert "played 100 messages" in player.output()
    np.testing.assert_array_equal(got.data, log["top_drive/speed"][1])
    stamps = [m.clock.sec * 10**9 + m.clock.nanosec for m in clock.msgs]
    assert stamps == list(log["top_drive/speed"][0])  # /clock = the bag time of each message
    # original timing at --rate 2: 20 ms apart in the log -> 10 ms apart as the player publishes them
    t_pub = np.asarray(src, dtype=float) * 1e-9
    assert len(t_pub) == 100 and np.all(np.diff(t_pub) >= 0)
    assert t_pub[-1] - t_pub[0] >= 0.8 * 99 * 0.010  # never earlier than scheduled
    assert 0.005 <= float(np.median(np.diff(t_pub))) <= 0.02


def test_loop_of_a_window_repeats_until_sigint(tmp_path: Path) -> None:
    log = _speed_log(10, 100.0)
    bag = write_float_bag(tmp_path / "short", log)
    ns = _ns()
    with RosProbe("play_probe_b") as probe:
        got = probe.collect(f"{ns}/top_drive/speed")
        with NodeProcess("drill_twin.ros.player_node", name="player",
                         args=[str(bag), "--loop", "--wait-s", "300", "--remap", f"top_drive/speed:={ns}/top_drive/speed",
                               "--start-s", "0.05"]) as player:
            probe.spin_until(lambda: len(got) >= 12, 60, "12 samples of a looped 5-sample window")
            assert player.stop(signal.SIGINT) == 0, player.output()
    vals = np.asarray(got.data[:10])
    np.testing.assert_array_equal(vals, np.tile(log["top_drive/speed"][1][5:], 2))  # samples 5..9, twice


def test_ros1_field_log_drives_the_controller_node(tmp_path: Path) -> None:
    n = 60
    log = _speed_log(n, 50.0)
    bag = write_float_bag1(tmp_path / "field.bag", log)  # a ROS 1 log: converted to CDR on playback
    ns = _ns()
    with RosProbe("play_probe_c") as probe, start_controller(lockstep=False, namespace=ns) as ctrl:
        cmd = probe.collect(f"{ns}/top_drive/torque_cmd")
        probe.wait_for_publishers(f"{ns}/top_drive/torque_cmd", timeout=30)
        with NodeProcess("drill_twin.ros.player_node", name="player",
                         args=[str(bag), "--wait-s", "300", "--remap", f"top_drive/speed:={ns}/top_drive/speed"]
                         ) as player:
            probe.spin_until(lambda: len(cmd) >= n, 60, f"{n} torque commands from the controller")
            assert player.wait(30) == 0, player.output()
        probe.spin_for(0.3)
        assert ctrl.alive(), ctrl.output()
    torque = np.asarray(cmd.data)
    assert len(torque) == n  # one command per played speed sample
    assert np.all(np.isfinite(torque)) and np.ptp(torque) > 0.0  # it reacts to the log's speed


@pytest.mark.parametrize(
    ("argv", "pattern"),
    [
        (["play", "{tmp}/missing"], "error: no such bag"),
        (["play", "{bag}", "--rate", "0"], "error: --rate = 0 is outside"),
        (["play", "{bag}", "--remap", "top_drive/speed"], "error: --remap 'top_drive/speed' must look like OLD:=NEW"),
        (["play", "{bag}", "--topics", "dmm/tob"], "error: topic 'dmm/tob' not in"),
        (["play", "{bag}", "--start-s", "2", "--end-s", "1"], "error: --end-s (1.0 s) is before --start-s (2.0 s)"),
        (["play", "{bag}", "--start-s", "10"], "error: bag {bag}: no messages from 10 s to the end (the bag spans 0 to 0.080 s)"),
    ],
    ids=["missing", "rate", "remap", "topic", "window-order", "window-empty"],
)
def test_play_bad_input_is_one_line(tmp_path: Path, argv: list[str], pattern: str,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_float_bag(tmp_path / "b", _speed_log(5, 50.0))
    args = [a.format(tmp=tmp_path, bag=bag) for a in argv]
    assert cli_main(args) == 2  # fails before any ROS start
    err = capsys.readouterr().err
    assert err.startswith(pattern.format(bag=bag)) and err.count("\n") == 1


def test_player_console_error_exit(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "drill_twin.ros.player_node", str(tmp_path / "nope")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.startswith("error: no such bag") and "Traceback" not in r.stderr


def test_topics_of_types_not_installed_are_skipped_with_a_warning(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from drill_twin.io.numeric import encode_scalar_only

    store = get_typestore(Stores.ROS2_KILTED)
    store.register(get_types_from_msg("float32 data\nstring unit\n", "rig_msgs/msg/Sample"))
    sample = store.types["rig_msgs/msg/Sample"]
    with Writer(tmp_path / "mixed", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        rig = w.add_connection("/rig/rpm", "rig_msgs/msg/Sample", typestore=store)
        spd = w.add_connection("/top_drive/speed", "std_msgs/msg/Float64", typestore=store)
        for k in range(5):
            w.write(rig, T0_NS + k * 10**7, store.serialize_cdr(sample(data=float(k), unit="rpm"), "rig_msgs/msg/Sample"))
            w.write(spd, T0_NS + k * 10**7 + 1, encode_scalar_only(np.array([float(k)]), "float64")[0])
    ns = _ns()
    with RosProbe("play_probe_d") as probe:
        got = probe.collect(f"{ns}/top_drive/speed")
        with NodeProcess("drill_twin.ros.player_node", name="player",
                         args=[str(tmp_path / "mixed"), "--wait-s", "300",
                               "--remap", f"top_drive/speed:={ns}/top_drive/speed"]) as player:
            probe.spin_until(lambda: len(got) >= 5, 60, "5 played samples")
            assert player.wait(30) == 0, player.output()
            out = player.output()
    assert got.data == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert "not playing /rig/rpm" in out and "played 5 messages" in out
