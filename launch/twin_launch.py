"""Launch the twin on a full ROS 2 install: ``ros2 launch drill_twin twin_launch.py``.

Arguments: ``controller`` (stiff|softspeed|ztorque|none: ``none`` leaves the slot for your
own top-drive controller), ``mode`` (lockstep|realtime), ``namespace`` (e.g. rig1),
``params_file`` (default: the installed config/twin.yaml). No logic lives here: which
nodes run and their own parameters (``mode``, ``strategy``, ``use_sim_time``: the plant is
the clock in lock-step, the controller runs on sim time) come from
:func:`drill_twin.runtime.graph.twin_node_params`, the function ``drill-twin up`` uses,
so the two start the same graph.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from drill_twin.runtime.graph import CONTROLLERS, MODES, twin_node_params


def _nodes(context):
    mode = LaunchConfiguration("mode").perform(context)
    controller = LaunchConfiguration("controller").perform(context)
    ns = LaunchConfiguration("namespace").perform(context)
    params = LaunchConfiguration("params_file").perform(context)
    own = twin_node_params(mode, controller)
    nodes = [Node(package="drill_twin", executable="plant_node", name="plant_node", namespace=ns, output="screen",
                  parameters=[params, own["plant_node"]])]
    if "controller_node" in own:  # not with controller:=none (your own controller takes the slot)
        nodes.append(Node(package="drill_twin", executable="controller_node", name="controller_node", namespace=ns,
                          output="screen", parameters=[params, own["controller_node"]]))
    return nodes


def generate_launch_description() -> LaunchDescription:
    default_params = os.path.join(get_package_share_directory("drill_twin"), "config", "twin.yaml")
    return LaunchDescription([
        DeclareLaunchArgument("controller", default_value="stiff", description="|".join(CONTROLLERS)),
        DeclareLaunchArgument("mode", default_value="lockstep", description="|".join(MODES)),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the whole twin"),
        DeclareLaunchArgument("params_file", default_value=default_params, description="params YAML"),
        OpaqueFunction(function=_nodes),
    ])
