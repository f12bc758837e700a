<?xml version="1.0"?>
<package format="3">
  <name>avr_nodes</name>
  <version>0.1.0</version>
  <description>Active viewpoint selection for object recognition (Deinzer et al.): the ROS-free recognition and planning core and the rclpy nodes that run it.</description>
  <maintainer email="avr-maintainers@example.org">avr maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>avr_interfaces</exec_depend>
  <!-- no dependency on the simulation package: it depends on avr_nodes and registers its renderer, simulator and
       nodes by Python entry points (group avr.simulation, avr_nodes/simulation.py) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <!-- kinematics from the arm URDF (core.kinematics): ROS 2 packages pinocchio (ros-jazzy-pinocchio); PyPI: pin -->
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-pywt</exec_depend>
  <!-- pip keys (no apt package): on a ROS install give them to pip in a venv, not to rosdep (README) -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <!-- collision-free timed motion (core.motion): OMPL's Python wheel (RRT-Connect) and toppra -->
  <exec_depend>python3-ompl-pip</exec_depend>
  <exec_depend>python3-toppra-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
