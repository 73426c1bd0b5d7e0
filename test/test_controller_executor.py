"""controller_node spins on rclpy's EventsExecutor: it still answers each sample with exactly one reply.

In one process, over loopback DDS: a probe node publishes top_drive/speed samples and collects
top_drive/torque_cmd; both nodes spin on the executor the controller's main loop uses.
"""

from __future__ import annotations

import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from drill_twin import topics  # noqa: E402
from drill_twin.core.simulate import make_controller  # noqa: E402
from drill_twin.ros.common import CONTROL_QOS  # noqa: E402
from drill_twin.ros.controller_node import ControllerNode, _events_executor  # noqa: E402


@pytest.fixture
def context(ros_env):
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _spin_until(ex, done, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        ex.spin_once(timeout_sec=0.05)


def test_controller_answers_each_sample_once_on_the_events_executor(context):
    node = ControllerNode(context=context)
    probe = rclpy.create_node("executor_probe", context=context)
    try:
        plain = SingleThreadedExecutor(context=context)
        plain.add_node(node)
        ex = _events_executor(node, plain)
        assert type(ex).__name__ == "EventsExecutor"
        assert node in ex.get_nodes() and node not in plain.get_nodes()
        ex.add_node(probe)
        got: list[float] = []
        pub = probe.create_publisher(Float64, topics.TOP_SPEED, CONTROL_QOS)
        probe.create_subscription(Float64, topics.TORQUE_CMD, lambda m: got.append(m.data), CONTROL_QOS)
        _spin_until(ex, lambda: pub.get_subscription_count() >= 1 and probe.count_publishers(topics.TORQUE_CMD) >= 1
                    and node.pub_cmd.get_subscription_count() >= 1, 30.0, "discovery")
        ref = make_controller(node.cfg)
        samples = [0.0, 2.5, 7.0, 11.0, 12.4]
        for i, w in enumerate(samples):
            pub.publish(Float64(data=w))
            _spin_until(ex, lambda: len(got) > i, 30.0, f"the reply to sample {i}")
            assert got[i] == ref.update(w, node.period_s)  # the same law, bit for bit
        ex.spin_once(timeout_sec=0.1)
        assert len(got) == len(samples) and node.replies == len(samples)
    finally:
        probe.destroy_node()
        node.destroy_node()


def test_without_an_events_executor_the_node_stays_on_its_executor(context, monkeypatch):
    monkeypatch.setitem(sys.modules, "rclpy.experimental", None)  # an rclpy without one: the import fails
    node = ControllerNode(context=context)
    try:
        plain = SingleThreadedExecutor(context=context)
        plain.add_node(node)
        assert _events_executor(node, plain) is plain
        assert node in plain.get_nodes()
    finally:
        node.destroy_node()
