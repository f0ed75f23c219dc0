<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>go1_hw_bridge</name>
  <version>0.1.0</version>
  <description>ROS 2 bridge to the real Unitree Go1 over the low-level UDP interface (SDK v3.8).</description>
  <maintainer email="maintainers@impaired-loco.example.org">impaired_loco maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>impaired_loco_interfaces</exec_depend>
  <exec_depend>impaired_loco_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip-only: impaired-loco unitree-legged-sdk python-can mujoco
       Installed from requirements-onboard.txt (with requirements-onboard.lock; requirements.txt in the pip
       world), never by rosdep: these have no rosdep key, or one that names an apt copy (python3-can,
       python3-matplotlib) which pip then could not replace ("installed by debian"). impaired-loco is this
       repository's core package (pip install -e .). -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- The tests start the policy node and joy_teleop, with bring-up's process launcher and graph client. -->
  <test_depend>impaired_loco_bringup</test_depend>
  <test_depend>impaired_loco_controller</test_depend>
  <test_depend>impaired_loco_teleop</test_depend>
  <test_depend>python3-yaml</test_depend>
  <test_depend>geometry_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
