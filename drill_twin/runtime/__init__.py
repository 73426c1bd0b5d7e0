"""The twin's runtime, free of ROS: supervision of one :class:`~drill_twin.core.plant.SteppedTwin`.

:mod:`drill_twin.runtime.supervisor` holds everything a plant node does besides moving
messages and keeping time: the watchdog / fallback state machine (with the bumpless
internal speed loop), the command checks, the health counters, the running severity and
the final report. It imports no rclpy, so it is tested without DDS
(``test/test_supervisor.py``); :mod:`drill_twin.ros.plant_node` only translates messages,
paces the loop and calls it.
"""

__all__: list[str] = []
