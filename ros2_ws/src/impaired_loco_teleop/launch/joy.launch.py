"""Drive with a joystick on a full ROS 2 install: the `joy` package's game_controller_node and joy_teleop.

    ros2 launch impaired_loco_teleop joy.launch.py [controller:=xbox|playstation|go1_remote]
        [policy:=go1_fault_aware]

controller:=go1_remote starts no joystick driver: hw_bridge_node publishes the Go1 remote on /joy. The pip world
has no `launch` and no `joy` package; there `python -m impaired_loco_bringup.cli joy` starts gamepad_node
(evdev, the same layout) and joy_teleop (impaired_loco_bringup/cli.py, joy_specs).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = "impaired_loco_teleop"


def generate_launch_description() -> LaunchDescription:
    controller = LaunchConfiguration("controller")
    policy = LaunchConfiguration("policy")
    is_remote = PythonExpression(["'", controller, "' == 'go1_remote'"])
    return LaunchDescription([
        DeclareLaunchArgument("controller", default_value="xbox",
                              description="mapping in config/joy/: xbox, playstation, go1_remote"),
        DeclareLaunchArgument("policy", default_value="go1_fault_aware",
                              description="bundle whose command ranges full stick reaches"),
        Node(package="joy", executable="game_controller_node", output="screen", condition=UnlessCondition(is_remote),
             parameters=[{"autorepeat_rate": 20.0}]),
        Node(package=PACKAGE, executable="joy_teleop", output="screen",
             parameters=[PathJoinSubstitution([FindPackageShare(PACKAGE), "config", "joy_teleop.yaml"]),
                         {"mapping": controller, "policy": policy}]),
    ])
