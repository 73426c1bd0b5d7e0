"""The recorder as a real process over real DDS (loopback): SIGINT, SIGTERM, kill -9, sim time.

The publishers live on a probe node in the test process (test/rosutil.py); the recorder
is ``python -m drill_twin.ros.recorder_node`` (or ``drill-twin record``) in its own
process. Bags are checked with drill_twin's reader and, independently, rosbags' AnyReader.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rosutil import NodeProcess, RosProbe, loopback_env

pytestmark = pytest.mark.ros


def _ns() -> str:
    """A namespace of its own per test: other graphs on the same ROS domain cannot interfere."""
    import uuid

    return f"/t{uuid.uuid4().hex[:10]}"


def _publishers(probe: RosProbe, rate_hz: float = 100.0):
    """top_drive/speed = wall time [s] (Float64) and custom/count = 0, 1, 2... (Int32), both at rate_hz."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64, Int32

    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    speed = probe.node.create_publisher(Float64, "top_drive/speed", qos)
    count = probe.node.create_publisher(Int32, "custom/count", qos)
    state = {"i": 0, "last": 0.0}

    def tick() -> None:
        now = time.time()
        speed.publish(Float64(data=now))
        count.publish(Int32(data=state["i"]))
        state["i"] += 1
        state["last"] = now

    state["timer"] = probe.node.create_timer(1.0 / rate_hz, tick)
    state["pubs"] = (speed, count)
    return state


def _stop_and_await_acks(probe: RosProbe, state) -> None:
    """Stop publishing, then wait until the recorder has acknowledged every message (a condition, not a sleep)."""
    from rclpy.duration import Duration

    state["timer"].cancel()
    for pub in state["pubs"]:
        assert pub.wait_for_all_acked(Duration(seconds=30)), f"{pub.topic_name}: not acknowledged in 30 s"


def _anyreader_counts(bag: Path) -> dict[str, int]:
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        out: dict[str, int] = {}
        for conn, _, _ in reader.messages(connections=reader.connections):
            out[conn.topic] = out.get(conn.topic, 0) + 1
        return out


def test_sigint_closes_a_readable_bag_and_discovers_user_types(tmp_path: Path) -> None:
    from drill_twin.io import bag_info, read_float_series

    out = tmp_path / "bag"
    ns = _ns()
    with RosProbe("rec_probe_a", namespace=ns) as probe, NodeProcess(
        "drill_twin.ros.recorder_node", args=["--out", str(out), "--topics", "top_drive/speed", "custom/count"],
        name="recorder", namespace=ns,
    ) as rec:
        state = _publishers(probe)
        # the recorder knows top_drive/speed's type; custom/count's type it must find in the graph
        probe.wait_for_subscribers(f"{ns}/top_drive/speed", timeout=30)
        probe.wait_for_subscribers(f"{ns}/custom/count", timeout=30)
        start = state["i"]  # let 150 messages flow (counted, not timed)
        probe.spin_until(lambda: state["i"] >= start + 150, 60, "150 messages published", procs=[rec])
        _stop_and_await_acks(probe, state)
        assert rec.stop(signal.SIGINT) == 0, rec.output()
        log = rec.output()
    assert "Traceback" not in log and "recorded" in log
    assert (out / "metadata.yaml").is_file()
    info = bag_info(out)
    assert info.damage is None
    types = {t.name: t.msgtype for t in info.topics}
    assert types == {f"{ns}/top_drive/speed": "std_msgs/msg/Float64", f"{ns}/custom/count": "std_msgs/msg/Int32"}
    got = read_float_series(out, ["top_drive/speed", "custom/count"])
    counter = got["custom/count"].values
    assert len(counter) > 20
    np.testing.assert_array_equal(np.diff(counter), 1.0)  # reliable, nothing dropped between first and last
    assert counter[-1] == state["i"] - 1  # and nothing lost at the end: every acknowledged message is in the bag
    speed = got["top_drive/speed"]
    lag_s = speed.t_ns * 1e-9 - speed.values  # stamp = node (wall) clock at reception, after publishing
    assert np.all(lag_s > -1e-3) and np.median(lag_s) < 0.5
    assert _anyreader_counts(out) == {t.name: t.count for t in info.topics}


@pytest.mark.slow
def test_kill_9_loses_at_most_the_last_second_and_repair_restores_metadata(tmp_path: Path) -> None:
    from drill_twin.cli import main as cli_main
    from drill_twin.io import bag_info, read_float_series

    out = tmp_path / "bag"
    ns = _ns()
    with RosProbe("rec_probe_b", namespace=ns) as probe, NodeProcess(
        "drill_twin.ros.recorder_node", {"flush_period_s": 0.5},
        args=["--out", str(out), "--topics", "top_drive/speed"], name="recorder", namespace=ns,
    ) as rec:
        state = _publishers(probe)
        probe.wait_for_subscribers(f"{ns}/top_drive/speed", timeout=30)
        start = state["i"]  # 250 messages (~2.5 s at 100 Hz): several flushes of 0.5 s, counted, not timed
        probe.spin_until(lambda: state["i"] >= start + 250, 60, "250 messages published", procs=[rec])
        rec.kill()
        t_kill = state["last"]  # the last value published before the kill
    assert not (out / "metadata.yaml").exists()
    fs = read_float_series(out, ["top_drive/speed"])["top_drive/speed"]
    assert len(fs) > 50
    lost_s = t_kill - fs.values[-1]
    assert 0.0 <= lost_s <= 1.0, f"lost the last {lost_s:.3f} s"
    assert np.all(np.diff(fs.values) > 0)
    info = bag_info(out)
    assert info.damage and "metadata.yaml missing" in info.damage
    assert info.message_count == len(fs)
    assert cli_main(["bag", "repair", str(out)]) == 0
    assert (out / "metadata.yaml").is_file() and bag_info(out).damage is None
    assert _anyreader_counts(out) == {f"{ns}/top_drive/speed": len(fs)}


@pytest.mark.parametrize("record_clock", [True, False], ids=["clock-recorded", "clock-not-recorded"])
def test_cli_record_sigterm_with_sim_time_stamps(tmp_path: Path, record_clock: bool) -> None:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    from drill_twin.io import read_float_series

    out = tmp_path / "bag"
    exe = Path(sys.executable).with_name("drill-twin")
    ns = _ns()
    topics = ["top_drive/speed", "/clock"] if record_clock else ["top_drive/speed"]
    proc = subprocess.Popen([str(exe), "record", "--out", str(out), "--topics", *topics,
                             "--use-sim-time", "--ros-args", "-r", f"__ns:={ns}"], env=loopback_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    try:
        with RosProbe("rec_probe_c", namespace=ns) as probe:
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
            speed = probe.node.create_publisher(Float64, "top_drive/speed", qos)
            clock = probe.node.create_publisher(Clock, "/clock", qos)
            probe.wait_for_subscribers(f"{ns}/top_drive/speed", timeout=30)
            probe.wait_for_subscribers("/clock", timeout=30)
            # our writers must have matched all the recorder's readers, or the first ticks are lost:
            # it reads /clock twice (rclpy's time source, best effort, and its own reliable reader
            # that stamps the messages), so two on /clock
            probe.spin_until(lambda: speed.get_subscription_count() >= 1 and clock.get_subscription_count() >= 2,
                             30, "our writers to match the recorder's readers")
            t0_ns = 500 * 10**9
            n = 200
            for k in range(n):  # sim time advances 10 ms per sample, much faster than wall time
                msg = Clock()
                msg.clock.sec, msg.clock.nanosec = divmod(t0_ns + k * 10_000_000, 10**9)
                clock.publish(msg)
                speed.publish(Float64(data=float(k)))
                probe.spin_for(0.002)
            from rclpy.duration import Duration

            for pub in (clock, speed):  # every message acknowledged by the recorder before the stop
                assert pub.wait_for_all_acked(Duration(seconds=30))
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    assert proc.returncode == 0, output
    assert "Traceback" not in output
    got = read_float_series(out, ["top_drive/speed"])["top_drive/speed"]
    np.testing.assert_array_equal(got.values, np.arange(float(n)))  # reliable: every sample
    from drill_twin.io import bag_info

    assert {t.name for t in bag_info(out).topics} == ({f"{ns}/top_drive/speed", "/clock"} if record_clock
                                                       else {f"{ns}/top_drive/speed"})
    # stamps are the sim time at publication: sample k exactly at its /clock tick, not wall time
    np.testing.assert_array_equal(got.t_ns, t0_ns + np.arange(n, dtype=np.int64) * 10_000_000)


@pytest.mark.parametrize("msgtype", ["diagnostic_msgs/msg/DiagnosticArray", "std_msgs/msg/Float64MultiArray",
                                     "rosgraph_msgs/msg/Clock", "std_msgs/msg/Float64"])
def test_definition_from_the_python_class_matches_rosbags(msgtype: str) -> None:
    """The fallback for types rosbags does not know: same fields, same RIHS01 hash as rosbags' own store."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from drill_twin.ros.recorder_node import msgdef_from_class

    ours = get_typestore(Stores.EMPTY)
    ours.register(get_types_from_msg(msgdef_from_class(msgtype), msgtype))
    ref = get_typestore(Stores.ROS2_KILTED)
    assert ours.hash_rihs01(msgtype) == ref.hash_rihs01(msgtype)
    assert ours.fielddefs[msgtype][1] == ref.fielddefs[msgtype][1]


def test_duration_stops_by_itself_with_a_closed_bag(tmp_path: Path) -> None:
    from drill_twin.io import bag_info

    out = tmp_path / "bag"
    ns = _ns()
    with RosProbe("rec_probe_d", namespace=ns) as probe, NodeProcess(
        "drill_twin.ros.recorder_node", args=["--out", str(out), "--topics", "top_drive/speed", "--duration-s", "1.5"],
        name="recorder", namespace=ns,
    ) as rec:
        state = _publishers(probe)
        # no handshake: the recorder may stop before discovery completes on a loaded machine
        probe.spin_until(lambda: not rec.alive(), 30, "the recorder to stop after --duration-s")
        assert rec.wait(5) == 0, rec.output()
    info = bag_info(out)
    assert info.damage is None and (out / "metadata.yaml").is_file()
    assert info.message_count <= state["i"]

