"""The private rclpy APIs the nodes rely on, in one place (tested by test/test_rclpy_compat.py).

Each is used where the public API has no equivalent; a change in rclpy breaks the test, which
names the function here, rather than a node at run time:

- :func:`drive_own_ros_time`: a lock-step plant IS the clock: it sets its own ROS time from the
  sim time it publishes (``ROSClock._set_ros_time_is_active``), instead of subscribing to its own
  ``/clock`` (``use_sim_time``), which costs a third of the step;
- :func:`drop_parameter_event_publisher`: the read-only view has no publisher at all; rclpy
  creates ``/parameter_events`` in ``Node.__init__`` (``Node._parameter_event_publisher``);
- :func:`take_message`: a node that is never spun (the view's reader, the recorder's drain at a
  stop) takes what a subscription holds from its handle (``Subscription.handle.take_message``).
"""

from __future__ import annotations

from typing import Any

__all__ = ["drive_own_ros_time", "drop_parameter_event_publisher", "take_message"]


def drive_own_ros_time(node: Any) -> None:
    """Make ``node``'s ROS clock report the time set by ``set_ros_time_override`` (no /clock reader)."""
    node.get_clock()._set_ros_time_is_active(True)


def drop_parameter_event_publisher(node: Any) -> None:
    """Destroy the ``/parameter_events`` publisher rclpy gives every node (idempotent)."""
    pub = getattr(node, "_parameter_event_publisher")
    if pub is not None:
        node.destroy_publisher(pub)
        node._parameter_event_publisher = None


def take_message(sub: Any, raw: bool) -> tuple[Any, Any] | None:
    """One message the subscription holds, with its info (``(msg or bytes, info)``), or None.

    The caller holds ``sub.handle`` (``with sub.handle:``) around a series of takes."""
    return sub.handle.take_message(sub.msg_type, raw)
