<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>impaired_loco_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the impaired-joint Go1 stack: the launch files, the project CLI for the pip world, the demo, the process launcher and graph client they share, and the TF publisher; its tests run the nodes of several packages together.</description>
  <maintainer email="maintainers@impaired-loco.example.org">impaired_loco maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>impaired_loco_interfaces</exec_depend>
  <exec_depend>impaired_loco_ros</exec_depend>
  <!-- The packages whose nodes it starts. -->
  <exec_depend>go1_sim_bridge</exec_depend>
  <exec_depend>impaired_loco_controller</exec_depend>
  <exec_depend>impaired_loco_teleop</exec_depend>
  <exec_depend>impaired_loco_recording</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <!-- pip-only: impaired-loco
       This repository's core package (pip install -e .). -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-numpy</test_depend>
  <test_depend>python3-yaml</test_depend>
  <test_depend>python3-evdev</test_depend>
  <!-- pip-only (tests): rosbags mcap mcap-ros2-support mujoco -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
