<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bi3d_ros</name>
  <version>0.1.0</version>
  <description>The rclpy layer of bi3d: message conversions, QoS, DDS defaults, recorder, replay, evaluation over a running stack.</description>
  <maintainer email="bi3d@example.org">bi3d developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>bi3d</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>bi3d_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>shape_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
