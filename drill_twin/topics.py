"""The topic contract of the twin (names relative, so ``-r __ns:=/rig1`` namespaces a twin).

Every topic carries ``std_msgs/msg/Float64`` in SI units, except ``/clock`` and
``/diagnostics``. No ROS import here: the names are shared by the nodes, the recorder,
the calibrator's defaults and the docs.
"""

__all__ = ["BIT_SPEED", "TOB", "WOB", "TOP_SPEED", "TOP_TORQUE", "TORQUE_CMD", "SPEED_REF", "CLOCK", "DIAGNOSTICS",
           "MONITOR", "MONITOR_COLUMNS", "MONITOR_TYPE", "PLANT_TOPICS", "CONTROLLER_TOPICS", "FLOAT64",
           "ESTIMATE_BIT_SPEED", "ESTIMATE_BIT_SPEED_STD", "ESTIMATE_TOB", "ESTIMATE_SEVERITY", "ESTIMATE_TOPICS"]

BIT_SPEED = "dmm/bit_speed"  # [rad/s], dmm_rate_hz, plant -> out
TOB = "dmm/tob"  # torque on bit [N m], dmm_rate_hz, plant -> out
WOB = "dmm/wob"  # weight on bit [N], dmm_rate_hz, plant -> out
TOP_SPEED = "top_drive/speed"  # [rad/s], control rate, plant -> controller
TOP_TORQUE = "top_drive/torque"  # applied top torque [N m], control rate, plant -> controller
TORQUE_CMD = "top_drive/torque_cmd"  # [N m], one per top_drive/speed in lock-step, controller -> plant
# [rad/s], the plant's command input instead of torque_cmd when top_drive_mode is speed (one per
# top_drive/speed in lock-step; a controller, a user's node or a played bag publishes it)
SPEED_REF = "top_drive/speed_ref"
CLOCK = "/clock"  # rosgraph_msgs/Clock, lock-step only
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray
# the plant's batched copy of its outputs for viewers (std_msgs/Float64MultiArray, rows x MONITOR_COLUMNS,
# one row per control step, published every monitor_period_s of wall time while anyone subscribes): a
# live view reads ~20 messages a second instead of thousands, off the lock-step round trip
MONITOR = "twin/monitor"
MONITOR_TYPE = "std_msgs/msg/Float64MultiArray"
MONITOR_COLUMNS = ("t_s", "wall_s", "top_speed", "top_torque", "bit_speed", "tob", "wob")  # DMM cols NaN off-sample

# the live twin (estimator_node): its estimate of the downhole state from the surface topics, at the DMM rate
ESTIMATE_BIT_SPEED = "estimate/bit_speed"  # [rad/s], ensemble mean
ESTIMATE_BIT_SPEED_STD = "estimate/bit_speed_std"  # [rad/s], ensemble spread
ESTIMATE_TOB = "estimate/tob"  # [N m]
ESTIMATE_SEVERITY = "estimate/severity"  # [-], Eq. 33 over the last severity_window_s
ESTIMATE_TOPICS = (ESTIMATE_BIT_SPEED, ESTIMATE_BIT_SPEED_STD, ESTIMATE_TOB, ESTIMATE_SEVERITY)

FLOAT64 = "std_msgs/msg/Float64"
PLANT_TOPICS = (BIT_SPEED, TOB, WOB, TOP_SPEED, TOP_TORQUE)
CONTROLLER_TOPICS = (TORQUE_CMD, SPEED_REF)  # the command inputs of both top-drive modes (torque, speed)
