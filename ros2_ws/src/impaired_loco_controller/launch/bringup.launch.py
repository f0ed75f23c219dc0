"""Bring up a simulated trial on a full ROS 2 install: sim bridge, fault manager, policy node, TF, recorder.

    ros2 launch impaired_loco_controller bringup.launch.py [policy:=go1_fault_aware] [autostart:=false]
        [record:=true] [output_dir:=bags/my_trial]

The pip world has no `launch`; there `python -m impaired_loco_controller.cli bringup` starts the same nodes
with the same parameter files (impaired_loco_controller/cli.py, bringup_specs).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

CONTROLLER = "impaired_loco_controller"


def config(package: str, filename: str) -> PathJoinSubstitution:
    return PathJoinSubstitution([FindPackageShare(package), "config", filename])


def generate_launch_description() -> LaunchDescription:
    policy = LaunchConfiguration("policy")
    autostart = LaunchConfiguration("autostart")
    record = LaunchConfiguration("record")
    output_dir = LaunchConfiguration("output_dir")
    return LaunchDescription([
        DeclareLaunchArgument("policy", default_value="go1_fault_aware",
                              description="policy bundle: a name under policies/ or a directory"),
        DeclareLaunchArgument("autostart", default_value="false",
                              description="true: stand up and walk without ~/stand and ~/walk"),
        DeclareLaunchArgument("record", default_value="true", description="record the trial with trial_recorder"),
        DeclareLaunchArgument("output_dir", default_value="",
                              description="bag directory; empty = bags/trial_<UTC time>"),
        Node(package="go1_sim_bridge", executable="sim_bridge_node", output="screen",
             parameters=[config("go1_sim_bridge", "sim_bridge.yaml")]),
        Node(package=CONTROLLER, executable="fault_manager", output="screen",
             parameters=[config(CONTROLLER, "fault_manager.yaml")]),
        Node(package=CONTROLLER, executable="tf_publisher", output="screen",
             parameters=[config(CONTROLLER, "tf_publisher.yaml")]),
        Node(package=CONTROLLER, executable="policy_node", output="screen",
             parameters=[config(CONTROLLER, "policy_node.yaml"), {"policy": policy, "autostart": autostart}]),
        Node(package=CONTROLLER, executable="trial_recorder", output="screen", condition=IfCondition(record),
             parameters=[config(CONTROLLER, "trial_recorder.yaml"), {"output_dir": output_dir}]),
    ])
