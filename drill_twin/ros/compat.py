"""The private rclpy APIs the nodes rely on, in one place (tested by test/test_rclpy_compat.py).

Each is used where the public API has no equivalent; a change in rclpy breaks the test, which
names the function here, rather than a node at run time:

- :func:`drive_own_ros_time`: a lock-step plant IS the clock: it sets its own ROS time from the
  sim time it publishes (``ROSClock._set_ros_time_is_active``), instead of subscribing to its own
  ``/clock`` (``use_sim_time``), which costs a third of the step;
- :func:`drop_parameter_event_publisher`: the read-only view has no publisher at all; rclpy
  creates ``/parameter_events`` in ``Node.__init__`` (``Node._parameter_event_publisher``);
- :func:`take_message`: a node that is never spun (the view's reader, the recorder's drain at a
  stop) takes what a subscription holds from its handle (``Subscription.handle.take_message``);
- :class:`LeanWait`: the real-time plant waits for its deadline on a wait set of its command
  reader and its services only (``_rclpy.WaitSet``, as ``rclpy.wait_for_message`` does), not on
  an executor's, which costs a Python rebuild of every entity per wake.
"""

from __future__ import annotations

from contextlib import ExitStack
from typing import Any, Sequence

__all__ = ["drive_own_ros_time", "drop_parameter_event_publisher", "take_message", "LeanWait"]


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


class LeanWait:
    """Wait until one of ``subscriptions`` holds a message or one of ``services`` a request, or a timeout.

    ``wait(timeout_s)`` returns (the subscriptions that are ready, whether a service is). Nothing
    is taken: the caller takes the messages (:func:`take_message`) and leaves requests to its
    executor. The entities must outlive this object."""

    def __init__(self, context: Any, subscriptions: Sequence[Any], services: Sequence[Any] = ()) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        self._context = context
        self._subs = tuple(subscriptions)
        self._srvs = tuple(services)
        self._ws = _rclpy.WaitSet(len(self._subs), 0, 0, 0, len(self._srvs), 0, context.handle)

    def wait(self, timeout_s: float) -> tuple[list[Any], bool]:
        ws = self._ws
        with ExitStack() as handles:
            handles.enter_context(self._context.handle)
            ws.clear_entities()
            for sub in self._subs:
                handles.enter_context(sub.handle)
                ws.add_subscription(sub.handle)
            for srv in self._srvs:
                handles.enter_context(srv.handle)
                ws.add_service(srv.handle)
            ws.wait(max(0, int(timeout_s * 1e9)))
            ready = ws.get_ready_entities("subscription") if self._subs else []
            subs = [sub for sub in self._subs if sub.handle.pointer in ready]
            service = bool(self._srvs) and bool(ws.get_ready_entities("service"))
        return subs, service
