"""Launch the twin on a full ROS 2 install: ``ros2 launch drill_twin twin_launch.py``.

Arguments: ``controller`` (stiff|softspeed|ztorque|none: ``none`` leaves the slot for your
own top-drive controller), ``mode`` (lockstep|realtime), ``namespace`` (e.g. rig1),
``params_file`` (default: the installed config/twin.yaml). No logic lives here: the
nodes read everything from the params file and their parameters.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import LaunchConfigurationNotEquals
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    default_params = os.path.join(get_package_share_directory("drill_twin"), "config", "twin.yaml")
    controller = LaunchConfiguration("controller")
    mode = LaunchConfiguration("mode")
    ns = LaunchConfiguration("namespace")
    params = LaunchConfiguration("params_file")
    sim_time = PythonExpression(["'", mode, "' == 'lockstep'"])
    return LaunchDescription([
        DeclareLaunchArgument("controller", default_value="stiff", description="stiff|softspeed|ztorque|none"),
        DeclareLaunchArgument("mode", default_value="lockstep", description="lockstep|realtime"),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the whole twin"),
        DeclareLaunchArgument("params_file", default_value=default_params, description="params YAML"),
        Node(package="drill_twin", executable="plant_node", name="plant_node", namespace=ns, output="screen",
             parameters=[params, {"mode": mode, "use_sim_time": sim_time}]),
        Node(package="drill_twin", executable="controller_node", name="controller_node", namespace=ns,
             output="screen", condition=LaunchConfigurationNotEquals("controller", "none"),
             parameters=[params, {"strategy": controller, "use_sim_time": sim_time}]),
    ])
