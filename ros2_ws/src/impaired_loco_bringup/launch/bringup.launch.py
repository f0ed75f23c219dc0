"""Bring up a simulated trial on a full ROS 2 install: sim bridge, fault manager, policy node, TF, recorder.

    ros2 launch impaired_loco_bringup bringup.launch.py [policy:=go1_fault_aware] [autostart:=false]
        [record:=true] [output_dir:=bags/my_trial] [realtime:=true]

The nodes, parameter files and overrides come from the project CLI's `bringup` (impaired_loco_bringup.cli,
bringup_specs), given these arguments as its options: `python -m impaired_loco_bringup.cli bringup` in the
pip world and this file start the same nodes with the same parameters by construction, defaults included.
realtime:=true (the CLI's default) runs the sim bridge under `chrt --fifo` and the policy node at SCHED_FIFO
where this user may (root, CAP_SYS_NICE or an rtprio limit), as the CLI does. An output_dir that exists or
cannot be made (with record:=true) is refused before any node starts, and a node that exits while the trial
runs (a recorder on a full disk) stops the others, as the CLI does: one error line, exit code 1.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler, SetEnvironmentVariable
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from impaired_loco_bringup import cli
from impaired_loco_bringup.processes import NodeSpec, config_path

ARGUMENTS = {  # launch argument -> description; defaults are the CLI's
    "policy": "policy bundle: a name under policies/ or a directory",
    "autostart": "true: stand up and walk without ~/stand and ~/walk",
    "record": "record the trial with trial_recorder",
    "output_dir": "bag directory; empty = bags/trial_<UTC time>",
    "realtime": "SCHED_FIFO for the sim bridge and the policy node where allowed",
}


def cli_defaults() -> dict[str, str]:
    """The CLI's `bringup` defaults, as launch argument strings."""
    args = cli.parser().parse_args(["bringup"])
    values = {"policy": args.policy, "autostart": args.autostart, "record": args.record,
              "output_dir": args.out or "", "realtime": args.realtime}
    return {k: str(v).lower() if isinstance(v, bool) else str(v) for k, v in values.items()}


def cli_argv(value: dict[str, str]) -> list[str]:
    """The `bringup` command line that these launch argument values stand for."""
    argv = ["bringup", "--policy", value["policy"]]
    if value["autostart"].lower() == "true":
        argv.append("--autostart")
    if value["record"].lower() != "true":
        argv.append("--no-record")
    if value["output_dir"]:
        argv += ["--out", value["output_dir"]]
    if value["realtime"].lower() != "true":
        argv.append("--no-realtime")
    return argv


def node(spec: NodeSpec) -> Node:
    parameters = [str(config_path(spec.package, spec.params_file))] if spec.params_file else []
    if spec.params:
        parameters.append(dict(spec.params))
    prefix = f"chrt --fifo {spec.realtime_priority}" if spec.realtime_priority > 0 else None
    return Node(package=spec.package, executable=spec.executable, output="screen", parameters=parameters,
                arguments=list(spec.extra_args), prefix=prefix)


def stop_the_trial(event, context) -> None:
    if not context.is_shutdown:
        # `ros2 launch` logs the exception in one line, stops every process and exits 1.
        raise RuntimeError(f"{event.process_name} exited with code {event.returncode}; stopping the others")


def nodes(context) -> list:
    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    args = cli.parser().parse_args(cli_argv(value))
    if problem := cli.bag_dir_problem(args):
        raise RuntimeError(problem)  # while the description is read, before any process
    started = [node(spec) for spec in cli.bringup_specs(args)]
    return [*started, *(RegisterEventHandler(OnProcessExit(target_action=n, on_exit=stop_the_trial)) for n in started)]


def generate_launch_description() -> LaunchDescription:
    defaults = cli_defaults()
    return LaunchDescription([
        # rclpy checks array sizes at publish only when asked (a short list would send memory past it).
        SetEnvironmentVariable("ROS_PYTHON_CHECK_FIELDS", "1"),
        *(DeclareLaunchArgument(name, default_value=defaults[name], description=text)
          for name, text in ARGUMENTS.items()),
        OpaqueFunction(function=nodes),
    ])
