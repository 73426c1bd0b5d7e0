<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>drill_twin</name>
  <version>0.1.0</version>
  <description>ROS 2 digital twin of drill-string torsional vibration (stick-slip), after Lobo, Ritto, Castello and Batou.</description>
  <maintainer email="maintainers@drill-twin.invalid">drill_twin maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- pip-only (requirements.txt): numba, rosbags, mcap, dask[distributed], foxglove-sdk, lasio (LAS), dlisio (DLIS) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-websockets</test_depend>
  <!-- test-only, pip (requirements.txt): hypothesis, dliswriter (DLIS files written by another library) -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
