<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pantilt_control</name>
  <version>0.1.0</version>
  <description>Adaptive sliding control (eqs. 6-25) and feedback AVC with filtered-x LMS (eqs. 26-27) for the pan/tilt platform.</description>
  <maintainer email="maintainers@pantilt.dev">pantilt maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>pantilt_runtime</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <exec_depend>ament_index_python</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>builtin_interfaces</test_depend>
  <test_depend>rosgraph_msgs</test_depend>
  <test_depend>pantilt_hw</test_depend>
  <test_depend>stewart_disturbance</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
