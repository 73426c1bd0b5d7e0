"""The private rclpy APIs of drill_twin.ros.compat still do what the nodes need.

A change in rclpy fails here, naming the compat function, rather than in a node at run time.
Each runs on a real rclpy node (one local context; the only traffic is a node's own
publisher to its own subscription over loopback)."""

from __future__ import annotations

import time

import pytest

from drill_twin.ros import compat

pytestmark = pytest.mark.ros


@pytest.fixture
def node(ros_env):
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    ctx = Context()
    rclpy.init(context=ctx, args=[])
    n = Node("compat_probe", context=ctx, start_parameter_services=False)
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_drive_own_ros_time(node):
    from rclpy.time import Time

    clock = node.get_clock()
    assert not clock.ros_time_is_active
    compat.drive_own_ros_time(node)
    assert clock.ros_time_is_active
    clock.set_ros_time_override(Time(nanoseconds=1_230_000_000))
    assert clock.now().nanoseconds == 1_230_000_000  # the time we set, not the system's
    clock.set_ros_time_override(Time(nanoseconds=1_240_000_000))
    assert clock.now().nanoseconds == 1_240_000_000


def test_drop_parameter_event_publisher(node):
    def publishers():
        return {t for t, _ in node.get_publisher_names_and_types_by_node(node.get_name(), node.get_namespace())}

    assert node._parameter_event_publisher is not None  # rclpy still creates it
    compat.drop_parameter_event_publisher(node)
    assert node._parameter_event_publisher is None
    compat.drop_parameter_event_publisher(node)  # idempotent
    deadline = time.monotonic() + 30.0
    while "/parameter_events" in publishers():  # the graph catches up (a condition, bounded)
        assert time.monotonic() < deadline, publishers()
        time.sleep(0.02)
    node.set_parameters([])  # a node without it still takes parameter calls


def test_take_message_from_a_node_that_is_never_spun(node):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    sub = node.create_subscription(Float64, "compat_probe_topic", lambda _m: None, qos, raw=True)
    pub = node.create_publisher(Float64, "compat_probe_topic", qos)
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1:
        assert time.monotonic() < deadline, "the probe's own subscription never matched"
        time.sleep(0.01)
    with sub.handle:
        assert compat.take_message(sub, True) is None  # nothing yet
    pub.publish(Float64(data=2.5))
    got = None
    while got is None:
        assert time.monotonic() < deadline, "the published message never arrived"
        with sub.handle:
            got = compat.take_message(sub, True)
        time.sleep(0.005)
    raw, info = got
    assert isinstance(raw, bytes) and raw[4:12] == b"\x00\x00\x00\x00\x00\x00\x04@"  # CDR LE double 2.5
    assert int(info["source_timestamp"]) > 0  # the writer's stamp, which the recorder orders by


def test_lean_wait_wakes_for_a_message_or_a_request_and_times_out_otherwise(node):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    from rcl_interfaces.srv import ListParameters

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    sub = node.create_subscription(Float64, "compat_lean_topic", lambda _m, _i: None, qos)
    srv = node.create_service(ListParameters, "compat_lean_srv", lambda _req, resp: resp)
    pub = node.create_publisher(Float64, "compat_lean_topic", qos)
    cli = node.create_client(ListParameters, "compat_lean_srv")
    wait = compat.LeanWait(node.context, (sub,), (srv,))
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1 or not cli.service_is_ready():
        assert time.monotonic() < deadline, "the probe's own endpoints never matched"
        time.sleep(0.01)
    assert wait.wait(0.01) == ([], False)  # nothing: the timeout
    pub.publish(Float64(data=1.5))
    ready, service = wait.wait(30.0)
    assert ready == [sub] and not service
    with sub.handle:
        msg, info = compat.take_message(sub, False)
    assert msg.data == 1.5 and int(info["received_timestamp"]) > 0
    cli.call_async(ListParameters.Request())
    ready, service = wait.wait(30.0)
    assert ready == [] and service  # left to the executor
