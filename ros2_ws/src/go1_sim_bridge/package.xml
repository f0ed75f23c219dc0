<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>go1_sim_bridge</name>
  <version>0.1.0</version>
  <description>MuJoCo simulation of the Unitree Go1 behind the same ROS 2 interface as the real robot.</description>
  <maintainer email="maintainers@impaired-loco.example.org">impaired_loco maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>impaired_loco_interfaces</exec_depend>
  <exec_depend>impaired_loco_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- pip-only: impaired-loco mujoco pillow
       Installed from requirements-onboard.txt (with requirements-onboard.lock; requirements.txt in the pip
       world), never by rosdep: these have no rosdep key, or one that names an apt copy (python3-can,
       python3-matplotlib) which pip then could not replace ("installed by debian"). impaired-loco is this
       repository's core package (pip install -e .). -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-yaml</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
