"""The ROS 2 layer: thin nodes that convert messages to core calls and back.

``plant_node`` wraps :class:`drill_twin.core.plant.SteppedTwin`; ``controller_node`` wraps
:class:`drill_twin.core.controllers.PIController`. Importing this package does not import
rclpy; the node modules do.
"""

__all__: list[str] = []
