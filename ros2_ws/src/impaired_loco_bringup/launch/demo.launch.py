"""The demo on a full ROS 2 install: bringup with autostart, then the demo timeline, then shut down.

    ros2 launch impaired_loco_bringup demo.launch.py [policy:=go1_fault_aware]
        [fault:=FL_calf:zero_torque] [duration:=15] [output_dir:=bags/demo]
    ros2 run impaired_loco_recording trial_report bags/demo        # the report, once it has stopped

The timeline (wait for walk, 1.0 m/s forward, the fault after 5 s, stop) is impaired_loco_bringup.demo
with --scenario-only; in the pip world `python -m impaired_loco_bringup.demo` (make demo) does all of it,
the report included. An output_dir that exists is refused before anything starts (one error line, exit code 1):
the trial would run unrecorded, and trial_report would then read the old bag.
"""

from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    ExecuteProcess,
    IncludeLaunchDescription,
    OpaqueFunction,
    RegisterEventHandler,
    SetEnvironmentVariable,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.substitutions import FindPackageShare

from impaired_loco_bringup import cli


def refuse_an_existing_bag(context) -> list:
    out = LaunchConfiguration("output_dir").perform(context)
    if out and (problem := cli.bag_dir_problem(cli.parser().parse_args(["bringup", "--out", out]))):
        raise RuntimeError(problem)  # before any process: `ros2 launch` logs it in one line and exits 1
    return []


def generate_launch_description() -> LaunchDescription:
    policy = LaunchConfiguration("policy")
    fault = LaunchConfiguration("fault")
    duration = LaunchConfiguration("duration")
    output_dir = LaunchConfiguration("output_dir")
    bringup = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(
            PathJoinSubstitution([FindPackageShare("impaired_loco_bringup"), "launch", "bringup.launch.py"])
        ),
        launch_arguments={"policy": policy, "autostart": "true", "record": "true", "output_dir": output_dir}.items(),
    )
    scenario = ExecuteProcess(
        cmd=["python3", "-m", "impaired_loco_bringup.demo", "--scenario-only", "--fault", fault,
             "--duration", duration],
        output="screen",
    )
    return LaunchDescription([
        # rclpy checks array sizes at publish only when asked (a short list would send memory past it).
        SetEnvironmentVariable("ROS_PYTHON_CHECK_FIELDS", "1"),
        DeclareLaunchArgument("policy", default_value="go1_fault_aware",
                              description="policy bundle: a name under policies/ or a directory"),
        DeclareLaunchArgument("fault", default_value="FL_calf:zero_torque", description="JOINT:MODE, or none"),
        DeclareLaunchArgument("duration", default_value="15.0", description="s of walking in all"),
        DeclareLaunchArgument("output_dir", default_value="bags/demo", description="bag directory (must not exist)"),
        OpaqueFunction(function=refuse_an_existing_bag),
        bringup,
        scenario,
        # When the timeline is done, stop every node (the recorder closes the bag on the way out).
        RegisterEventHandler(OnProcessExit(target_action=scenario,
                                           on_exit=[EmitEvent(event=Shutdown(reason="demo timeline finished"))])),
    ])
