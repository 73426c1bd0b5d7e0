"""The twin's runtime, free of ROS: supervision of one :class:`~drill_twin.core.plant.SteppedTwin`.

:mod:`drill_twin.runtime.supervisor` holds everything a plant node does besides moving
messages and keeping time: the watchdog / fallback state machine (with the bumpless
internal speed loop), the command checks, the health counters, the running severity and
the final report. It imports no rclpy, so it is tested without DDS
(``test/test_supervisor.py``). Next to it, the plant's other decisions as state machines on
an injected clock: :mod:`~drill_twin.runtime.handshake` (the start-up handshake),
:mod:`~drill_twin.runtime.lockstep` (the reply waits, the first sample's re-sends, the conflict
hold, the end-of-run acknowledgement budget), :mod:`~drill_twin.runtime.diagnostics` (the
``/diagnostics`` level) and :mod:`~drill_twin.runtime.pacing` (the real-time pacer, the monitor
batches). :mod:`drill_twin.ros.plant_node` only translates messages, paces the loop and calls them.
For the estimator, :mod:`~drill_twin.runtime.pairing` makes surface samples of its two topics.
"""

__all__: list[str] = []
