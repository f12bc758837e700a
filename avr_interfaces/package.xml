<?xml version="1.0"?>
<package format="3">
  <name>avr_interfaces</name>
  <version>0.1.0</version>
  <description>The graph contract of avr: topic names, QoS profiles, frames and every conversion between avr core types and standard ROS 2 messages.</description>
  <maintainer email="avr-maintainers@example.org">avr maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
