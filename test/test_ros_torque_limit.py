"""controller_node: a torque_limit_nm changed while running takes effect from the next sample.

Before the fix only the controller's dataclass changed, not its compiled coefficients, so the
reply stayed unclamped.
"""

from __future__ import annotations

import pytest

from rosutil import RosProbe, start_controller

pytestmark = pytest.mark.ros


def test_a_runtime_torque_limit_change_clamps_the_next_reply(ros_env):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    with RosProbe() as probe:
        cmd = probe.collect("top_drive/torque_cmd")
        pub = probe.node.create_publisher(Float64, "top_drive/speed",
                                          QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        with start_controller(lockstep=False) as ctrl:
            probe.spin_until(lambda: pub.get_subscription_count() > 0 and probe.node.count_publishers(
                "top_drive/torque_cmd") > 0, 60.0, "the controller matched both ways", procs=[ctrl])
            pub.publish(Float64(data=0.0))  # at rest: KP Omega = 1.51 MN m, no limit yet
            probe.spin_until(lambda: len(cmd) == 1, 30.0, "the first reply", procs=[ctrl])
            assert cmd.data[0] > 1.4e6
            res = probe.set_params("controller_node", {"torque_limit_nm": 50e3})
            assert all(r.successful for r in res)
            pub.publish(Float64(data=0.0))
            probe.spin_until(lambda: len(cmd) == 2, 30.0, "the reply after the change", procs=[ctrl])
            assert cmd.data[1] == pytest.approx(50e3, abs=1e-9)
            vals = probe.get_params("controller_node", ["torque_limit_nm"])
            assert vals["torque_limit_nm"] == pytest.approx(50e3)
