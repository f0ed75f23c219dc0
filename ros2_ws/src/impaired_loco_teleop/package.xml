<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>impaired_loco_teleop</name>
  <version>0.1.0</version>
  <description>Driving the impaired-joint Go1 stack: keyboard teleop, joystick teleop (/joy to /cmd_vel with deadman and chords, one mapping per controller) and an evdev gamepad driver for the pip world.</description>
  <maintainer email="maintainers@impaired-loco.example.org">impaired_loco maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>impaired_loco_ros</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-evdev</exec_depend>
  <!-- pip-only: impaired-loco
       This repository's core package (pip install -e .): the bundle's command ranges full stick reaches. -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
