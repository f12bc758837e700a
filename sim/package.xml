<?xml version="1.0"?>
<package format="3">
  <name>avr_sim</name>
  <version>0.1.0</version>
  <description>pybullet simulation for avr: a Franka Panda carries the camera on a hemisphere around an object, with Gaussian motion noise.</description>
  <maintainer email="avr-maintainers@example.org">avr maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>avr_interfaces</exec_depend>
  <exec_depend>avr_nodes</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-pybullet-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
