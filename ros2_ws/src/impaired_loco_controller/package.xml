<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>impaired_loco_controller</name>
  <version>0.1.0</version>
  <description>The control loop of the impaired-joint Go1 stack: the policy node (policy, joint status estimator, 50 Hz deadline loop) and the fault manager.</description>
  <maintainer email="maintainers@impaired-loco.example.org">impaired_loco maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>impaired_loco_interfaces</exec_depend>
  <exec_depend>impaired_loco_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- pip-only: impaired-loco onnxruntime
       Installed from requirements-onboard.txt (with requirements-onboard.lock; requirements.txt in the pip
       world), never by rosdep: these have no rosdep key. impaired-loco is this repository's core package
       (pip install -e .). -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-yaml</test_depend>
  <test_depend>go1_sim_bridge</test_depend>
  <!-- pip-only (tests): mujoco torch -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
