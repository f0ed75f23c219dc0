<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>impaired_loco_recording</name>
  <version>0.1.0</version>
  <description>Trial recording of the impaired-joint Go1 stack: the trial recorder (rosbag2 MCAP bags), the re-indexer of a bag whose recorder was killed, and the trial report.</description>
  <maintainer email="maintainers@impaired-loco.example.org">impaired_loco maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>impaired_loco_interfaces</exec_depend>
  <exec_depend>impaired_loco_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip-only: impaired-loco rosbags mcap matplotlib
       Installed from requirements-onboard.txt (with requirements-onboard.lock; requirements.txt in the pip
       world), never by rosdep: these have no rosdep key, or one that names an apt copy (python3-matplotlib)
       which pip then could not replace ("installed by debian"). impaired-loco is this repository's core
       package (pip install -e .). -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>sensor_msgs</test_depend>
  <!-- pip-only (tests): mcap-ros2-support -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
