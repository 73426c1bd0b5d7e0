"""The live view of a running twin: pure server and page code (no rclpy here).

- :mod:`.state`: :class:`TwinView`, what the dashboard shows, built from decoded samples;
- :mod:`.cdr`: the few CDR decoders the view needs (``std_msgs/Float64``, ``/clock``);
- :mod:`.dashboard`: the HTTP server of the self-contained page (``assets/``) and its
  Server-Sent-Events stream;
- :mod:`.foxglove_bridge`: the Foxglove WebSocket server (foxglove-sdk), raw CDR with
  ROS 2 ``ros2msg`` schemas;
- :mod:`.layout`: the Foxglove layout shipped as ``config/foxglove_layout.json``.

The ROS side is :mod:`drill_twin.ros.view_node`; the command is ``drill-twin view``.
"""

from .state import TwinView, display_units

__all__ = ["TwinView", "display_units"]
