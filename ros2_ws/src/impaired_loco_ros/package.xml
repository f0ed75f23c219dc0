<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>impaired_loco_ros</name>
  <version>0.1.0</version>
  <description>What every node of the stack shares on the rclpy side: the QoS profiles of docs/INTERFACES.md, the robot-state topics every bridge publishes and one main() lifecycle (init, spin, clean shutdown, startup errors without a traceback).</description>
  <maintainer email="maintainers@impaired-loco.example.org">impaired_loco maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>impaired_loco_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- pip-only: impaired-loco
       This repository's core package (pip install -e .): the robot spec the state topics are built from. -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>geometry_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
