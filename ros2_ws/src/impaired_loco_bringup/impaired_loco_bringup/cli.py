"""Project command line for the pip world, where there is no `ros2` CLI (docs/runtime_controller.md).

    python -m impaired_loco_bringup.cli bringup [--policy P] [--autostart] [--no-record]
    python -m impaired_loco_bringup.cli state passive|stand|walk|damp
    python -m impaired_loco_bringup.cli cmd VX VY YAW [--duration S]
    python -m impaired_loco_bringup.cli teleop
    python -m impaired_loco_bringup.cli inject JOINT zero_torque|locked [--lock-position R] [--duration S]
    python -m impaired_loco_bringup.cli clear [JOINT]
    python -m impaired_loco_bringup.cli record [--out DIR]

Every command works on the ROS graph of the current ROS_DOMAIN_ID (and ROS_AUTOMATIC_DISCOVERY_RANGE), so
`bringup` in one terminal and the others in a second one, with the same environment, talk to each other.
On a full ROS install the same is `ros2 launch` / `ros2 run` / `ros2 service call` / `ros2 topic pub`.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from impaired_loco_bringup.processes import (
    REALTIME_PRIORITY,
    LaunchError,
    NodeSpec,
    ProcessGroup,
    executable_path,
    realtime_available,
)
from impaired_loco_ros.interrupts import interrupt_on_signals

if TYPE_CHECKING:  # rclpy is imported by the commands that talk to the graph only
    from impaired_loco_bringup.graph_client import GraphClient

REQUESTS = ("passive", "stand", "walk", "damp")
CMD_RATE = 10.0  # Hz, /cmd_vel while `cmd` runs (the policy node zeroes a command older than 0.5 s)
COMMAND_NAMES = (("vx", "m/s"), ("vy", "m/s"), ("yaw", "rad/s"))


def bringup_specs(args: argparse.Namespace) -> list[NodeSpec]:
    """The nodes of a simulated trial, as launch/bringup.launch.py starts them."""
    rt = REALTIME_PRIORITY if args.realtime and realtime_available() else 0
    specs = [
        NodeSpec("go1_sim_bridge", "sim_bridge_node", "sim_bridge.yaml", realtime_priority=rt),
        NodeSpec("impaired_loco_controller", "fault_manager", "fault_manager.yaml"),
        NodeSpec("impaired_loco_bringup", "tf_publisher", "tf_publisher.yaml"),
        NodeSpec("impaired_loco_controller", "policy_node", "policy_node.yaml",
                 {"policy": args.policy, "autostart": args.autostart, "realtime_priority": rt}),
    ]
    if args.record:
        params = {"output_dir": str(args.out)} if args.out else {}
        specs.append(NodeSpec("impaired_loco_recording", "trial_recorder", "trial_recorder.yaml", params))
    return specs


def bag_dir_problem(args: argparse.Namespace) -> str | None:
    """Why the trial's bag directory cannot be recorded into (it exists, or cannot be made there), or None. The
    recorder refuses it only once the other nodes run: checked first, a trial that would not be recorded never
    starts."""
    if not args.record:
        return None
    out = Path(args.out) if args.out is not None else Path("bags")
    if args.out is not None and out.exists():
        return (f"the bag directory {out} exists; give a new one (a bag is never appended to or overwritten), "
                "or remove it")
    parent = out.absolute().parent if args.out is not None else out.absolute()
    while not parent.exists():
        parent = parent.parent
    if not os.access(parent, os.W_OK):  # access(2) says EROFS for a read-only mount, even to root
        return f"cannot create the bag directory {out}: {parent} is not writable (a read-only mount?)"
    return None


def cmd_bringup(args: argparse.Namespace) -> int:
    if problem := bag_dir_problem(args):
        print(f"bringup: {problem}", file=sys.stderr)
        return 1
    interrupt_on_signals()
    group = ProcessGroup()  # output goes to this terminal, as with ros2 launch
    try:
        for spec in bringup_specs(args):
            group.start(spec)
        print(f"bringup: {', '.join(r.spec_name for r in group.running)} running on ROS_DOMAIN_ID "
              f"{os.environ.get('ROS_DOMAIN_ID', '0')}; Ctrl-C stops them", flush=True)
        while not group.exited():
            time.sleep(0.2)
        dead = group.exited()[0]
        print(f"bringup: {dead.spec_name} exited with code {dead.process.returncode}; stopping the others",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        # The policy node first, so the bridge damps the motors itself; the recorder closes its bag.
        codes = group.stop(["policy_node"])
        codes.update(group.stop())
        if codes:
            print("bringup: stopped " + ", ".join(f"{n} ({c})" for n, c in codes.items()))


def _client():
    from impaired_loco_bringup.graph_client import GraphClient

    return GraphClient("il_cli")


def cmd_state(args: argparse.Namespace) -> int:
    from impaired_loco_bringup.graph_client import GraphError

    with _client() as client:
        try:
            ok, message = client.policy_state(args.request, timeout=args.timeout)
        except GraphError as exc:
            print(f"state: {exc}", file=sys.stderr)
            return 1
    print(f"~/{args.request}: {message}")
    return 0 if ok else 1


def _inject(joint: str, mode: str, lock_position: float, duration: float, timeout: float) -> int:
    from impaired_loco_interfaces.srv import InjectFault

    from impaired_loco.faults import describe_faults
    from impaired_loco_bringup.graph_client import GraphError

    request = InjectFault.Request(joint=joint, mode=mode, lock_position=lock_position, duration=duration)
    with _client() as client:
        try:
            response = client.call(InjectFault, "/inject_fault", request, timeout=timeout)
        except GraphError as exc:
            print(f"inject: {exc}", file=sys.stderr)
            return 1
    faults = response.active_faults
    print(f"{'ok' if response.success else 'refused'}: {response.message}")
    print(f"faults in force: {describe_faults(list(faults.mode), list(faults.lock_position))}")
    return 0 if response.success else 1


def cmd_inject(args: argparse.Namespace) -> int:
    return _inject(args.joint, args.mode, args.lock_position, args.duration, args.timeout)


def cmd_clear(args: argparse.Namespace) -> int:
    return _inject(args.joint, "clear", math.nan, 0.0, args.timeout)


def clamp_note(command: tuple[float, float, float], ranges: Sequence[Sequence[float]], bundle: str) -> str | None:
    """One line naming what the policy node makes of each component of `command` outside `ranges` ((3, 2), the
    bundle's command ranges), or None when it takes the command as it is."""
    changes = []
    for (name, unit), value, (low, high) in zip(COMMAND_NAMES, command, ranges):
        if not math.isfinite(value):
            return f"cmd: the policy node rejects {name} {value} (not finite) and uses a zero command"
        if not low <= value <= high:
            changes.append(f"{name} {value:g} to {min(max(value, low), high):g} {unit} (range [{low:g}, {high:g}])")
    if not changes:
        return None
    return f"cmd: the policy node clamps {', '.join(changes)}: the command ranges of its bundle {bundle}"


def policy_command_ranges(client: GraphClient) -> tuple[Sequence[Sequence[float]], str] | None:
    """(command ranges, name) of the bundle the running policy node loaded, or None where it cannot be told."""
    from impaired_loco.policy_bundle import BundleError, read_command_ranges
    from impaired_loco_bringup.graph_client import POLICY_NODE, GraphError

    try:
        policy = client.get_parameters(POLICY_NODE, ["policy"], timeout=2.0)["policy"]
        return read_command_ranges(policy)  # the checks of the load the node made
    except (GraphError, BundleError):
        return None


def cmd_cmd(args: argparse.Namespace) -> int:
    from geometry_msgs.msg import Twist

    interrupt_on_signals()
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = args.vx, args.vy, args.yaw
    with _client() as client:
        pub = client.publisher(Twist, "/cmd_vel")
        if not client.wait_for_subscribers(pub, timeout=5.0):
            print("cmd: nobody subscribes to /cmd_vel yet (is the policy node running?); publishing anyway",
                  file=sys.stderr)
        elif (known := policy_command_ranges(client)) and (note := clamp_note((args.vx, args.vy, args.yaw), *known)):
            print(note, file=sys.stderr)
        until = "Ctrl-C" if args.duration <= 0 else f"{args.duration:.1f} s"
        print(f"cmd: /cmd_vel vx {args.vx} m/s, vy {args.vy} m/s, yaw {args.yaw} rad/s "
              f"at {CMD_RATE:.0f} Hz until {until}")
        end = time.monotonic() + args.duration if args.duration > 0 else math.inf
        try:
            while time.monotonic() < end:
                pub.publish(msg)
                time.sleep(1.0 / CMD_RATE)
        except KeyboardInterrupt:
            pass
        pub.publish(Twist())  # stop now, not after the policy node's timeout
        time.sleep(0.2)  # let the zero command go out before the client closes
    return 0


def _exec(package: str, executable: str, ros_args: list[str]) -> int:
    """Replace this process by a node (it gets the terminal and the signals directly)."""
    try:
        path = executable_path(package, executable)
    except LaunchError as exc:
        print(f"cli: {exc}", file=sys.stderr)
        return 1
    argv = [str(path), *(["--ros-args", *ros_args] if ros_args else [])]
    os.execv(argv[0], argv)
    return 1  # not reached


def cmd_teleop(args: argparse.Namespace) -> int:
    return _exec("impaired_loco_teleop", "teleop_keyboard", [])


def joy_specs(args: argparse.Namespace) -> list[NodeSpec]:
    """Joystick driving, as launch/joy.launch.py starts it: a /joy source (none for the Go1 remote, which the
    hardware bridge publishes) and joy_teleop with the controller's mapping."""
    specs = []
    if args.controller != "go1_remote":
        params = {"replay": str(args.replay)} if args.replay else {}
        specs.append(NodeSpec("impaired_loco_teleop", "gamepad_node", "gamepad_node.yaml", params))
    specs.append(NodeSpec("impaired_loco_teleop", "joy_teleop", "joy_teleop.yaml",
                          {"mapping": args.controller, "policy": args.policy}))
    return specs


def cmd_joy(args: argparse.Namespace) -> int:
    interrupt_on_signals()
    group = ProcessGroup()
    try:
        for spec in joy_specs(args):
            group.start(spec)
        print(f"joy: {', '.join(r.spec_name for r in group.running)} running; Ctrl-C stops them", flush=True)
        while not group.exited():
            time.sleep(0.2)
        dead = group.exited()[0]
        print(f"joy: {dead.spec_name} exited with code {dead.process.returncode}; stopping the others", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        group.stop()


def cmd_record(args: argparse.Namespace) -> int:
    return _exec("impaired_loco_recording", "trial_recorder", ["-p", f"output_dir:={args.out}"] if args.out else [])


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m impaired_loco_bringup.cli",
                                description="Run and drive the impaired_loco stack without the ros2 CLI.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    b = sub.add_parser("bringup", help="start sim bridge, fault manager, policy node and recorder")
    b.add_argument("--policy", default="go1_fault_aware", help="bundle name under policies/ or a path")
    b.add_argument("--autostart", action="store_true", help="stand up and walk without ~/stand and ~/walk")
    b.add_argument("--no-record", dest="record", action="store_false", help="no trial_recorder")
    b.add_argument("--out", type=Path, help="bag directory (default bags/trial_<UTC time>)")
    b.add_argument("--no-realtime", dest="realtime", action="store_false",
                   help="no SCHED_FIFO for the sim bridge and the policy node even where allowed")
    b.set_defaults(func=cmd_bringup)

    s = sub.add_parser("state", help="policy node state machine: call /policy_node/<request>")
    s.add_argument("request", choices=REQUESTS)
    s.add_argument("--timeout", type=float, default=10.0, help="s to wait for the service")
    s.set_defaults(func=cmd_state)

    c = sub.add_parser("cmd", help="publish a velocity command on /cmd_vel (10 Hz), then zero")
    c.add_argument("vx", type=float, help="forward, m/s")
    c.add_argument("vy", type=float, help="left, m/s")
    c.add_argument("yaw", type=float, help="counter-clockwise, rad/s")
    c.add_argument("--duration", type=float, default=0.0, help="s to publish (default 0: until Ctrl-C)")
    c.set_defaults(func=cmd_cmd)

    sub.add_parser("teleop", help="keyboard teleop (teleop_keyboard) in this terminal").set_defaults(func=cmd_teleop)

    j = sub.add_parser("joy", help="drive with a gamepad (gamepad_node + joy_teleop) or the Go1 remote (joy_teleop)")
    j.add_argument("--controller", default="xbox", choices=("xbox", "playstation", "go1_remote"),
                   help="mapping (config/joy/); go1_remote reads the /joy that hw_bridge_node publishes")
    j.add_argument("--policy", default="go1_fault_aware", help="bundle whose command ranges full stick reaches")
    j.add_argument("--replay", type=Path, help="play a gamepad recording instead of reading a device")
    j.set_defaults(func=cmd_joy)

    i = sub.add_parser("inject", help="inject a joint fault through /inject_fault and print the response")
    i.add_argument("joint", help="e.g. FL_calf")
    i.add_argument("mode", choices=("zero_torque", "locked"))
    i.add_argument("--lock-position", type=float, default=math.nan,
                   help="rad, for locked (default: where the joint is at the moment of the call)")
    i.add_argument("--duration", type=float, default=0.0, help="s the fault lasts (default 0: until cleared)")
    i.add_argument("--timeout", type=float, default=10.0, help="s to wait for the service")
    i.set_defaults(func=cmd_inject)

    cl = sub.add_parser("clear", help="clear faults (all, or one joint)")
    cl.add_argument("joint", nargs="?", default="all")
    cl.add_argument("--timeout", type=float, default=10.0, help="s to wait for the service")
    cl.set_defaults(func=cmd_clear)

    r = sub.add_parser("record", help="record a trial bag (trial_recorder) until Ctrl-C")
    r.add_argument("--out", type=Path, help="bag directory (default bags/trial_<UTC time>)")
    r.set_defaults(func=cmd_record)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except LaunchError as exc:
        print(f"cli: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
