"""The demo (`make demo`, `python -m impaired_loco_bringup.demo`): walk at 1 m/s, lose a knee, keep walking.

It starts sim_bridge_node (the robot lying, as a Go1 powers up), fault_manager, tf_publisher, trial_recorder and
policy_node (autostart: stand up, then walk) as separate processes on a private ROS graph (a random free
ROS_DOMAIN_ID, discovery on this host only), waits until the robot walks, commands 1.0 m/s forward, injects
`FL_calf zero_torque` after 5 s of walking, stops everything after 15 s of walking (SIGINT, then SIGTERM and
SIGKILL after timeouts), and prints the trial report of the recorded bag: how it started and when it was up,
distance, tracking RMSE before/after the fault, falls, the estimator's diagnosis, bag and plot paths. Its times,
like the live log's t, are seconds of walking: from the first walking command.

`--scenario-only` runs just the timeline (commands and the fault) against nodes that are already running in
this ROS_DOMAIN_ID; launch/demo.launch.py uses it on a full ROS install.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from impaired_loco_interfaces.msg import JointStatusEstimate
from impaired_loco_interfaces.srv import InjectFault
from nav_msgs.msg import Odometry

from impaired_loco import robot_spec as spec
from impaired_loco.policy_bundle import POLICIES_DIR, BundleError, resolve_bundle_path
from impaired_loco_bringup.graph_client import GraphClient, GraphError, latest_diagnostics, wait_for_walk
from impaired_loco_bringup.processes import (
    REALTIME_PRIORITY,
    LaunchError,
    NodeSpec,
    ProcessGroup,
    isolated_env,
    log_tail,
    realtime_available,
)
from impaired_loco_ros.interrupts import interrupt_on_signals
from impaired_loco_ros.qos import RELIABLE_QOS

DEFAULT_POLICY = "go1_fault_aware"
CMD_RATE = 10.0  # Hz, like a teleop
WALK_TIMEOUT = 90.0  # s for the nodes to start, the robot to stand up and the policy to walk


@dataclass(frozen=True)
class FaultSpec:
    joint: str  # short name
    mode: str  # zero_torque or locked

    @classmethod
    def parse(cls, text: str) -> "FaultSpec | None":
        """'FL_calf:zero_torque' (or 'FL_calf zero_torque'); 'none' for a trial without a fault.

        Raises:
            ValueError: for an unknown joint or mode.
        """
        if text.strip().lower() == "none":
            return None
        parts = text.replace(":", " ").split()
        if len(parts) != 2:
            raise ValueError(f"fault '{text}': expected JOINT:MODE, e.g. FL_calf:zero_torque, or none")
        joint = spec.resolve_joint(parts[0]).short_name
        if parts[1] not in ("zero_torque", "locked"):
            raise ValueError(f"fault mode '{parts[1]}': expected zero_torque or locked")
        return cls(joint, parts[1])


@dataclass(frozen=True)
class Timeline:
    speed: float = 1.0  # m/s forward
    duration: float = 15.0  # s of walking, from the first command
    fault_after: float = 5.0  # s of walking before the fault


def run_scenario(client: GraphClient, timeline: Timeline, fault: FaultSpec | None, group: ProcessGroup | None) -> None:
    """Command the walk, inject the fault, print a status line per second."""
    diagnostics = client.record(DiagnosticArray, "/diagnostics", RELIABLE_QOS)
    odom = client.record(Odometry, "/odom")
    status = client.record(JointStatusEstimate, "/joint_status", RELIABLE_QOS)
    cmd = client.publisher(Twist, "/cmd_vel")
    print("demo: waiting for the robot to stand up and walk")
    failure = group.failure if group is not None else lambda: None
    # The demo is the operator: a stand-up that a stalled state stream ended in damping is made once more.
    wait_for_walk(diagnostics, WALK_TIMEOUT, failure, on_state=lambda state: print(f"demo: policy node {state}"),
                  client=client, restands=1)
    # The demo's own run waits for the recorder too: the bag's first /cmd_vel is then the one that starts the
    # clock below, which its summary counts from.
    client.wait_for_subscribers(cmd, count=1 if group is None else 2)
    print(f"demo: walking; commanding {timeline.speed:.1f} m/s forward for {timeline.duration:.0f} s"
          + (f", {fault.joint} {fault.mode} after {timeline.fault_after:.0f} s" if fault else "")
          + "; t: s since the first command")
    start, start_wall = time.monotonic(), time.time()
    next_cmd, next_print, injected = start, start, False
    msg = Twist()
    msg.linear.x = timeline.speed
    while (elapsed := time.monotonic() - start) < timeline.duration:
        if reason := failure():
            raise RuntimeError(reason)
        if fault is not None and not injected and elapsed >= timeline.fault_after:
            request = InjectFault.Request(joint=fault.joint, mode=fault.mode, lock_position=math.nan)
            response = client.call(InjectFault, "/inject_fault", request)
            onset = onset_since(response, fault.joint, start_wall, elapsed, time.monotonic() - start)
            print(f"demo: t={onset:4.1f} s inject {fault.joint} {fault.mode}: {response.message}")
            injected = True
        if time.monotonic() >= next_cmd:
            cmd.publish(msg)
            next_cmd += 1.0 / CMD_RATE
        if time.monotonic() >= next_print:
            print("demo: " + status_line(elapsed, odom.latest(), status.latest(), diagnostics))
            next_print += 1.0
        time.sleep(0.01)
    cmd.publish(Twist())  # zero: stop before the nodes go


def onset_since(response: InjectFault.Response, joint: str, start_wall: float, called: float,
                answered: float) -> float:
    """s from the first command to the onset the fault manager stamped while it served the call (the summary's
    time of the fault; on a loaded machine the call took 0.2 s). Its clock is this wall clock unless it runs on
    sim time: then the onset falls outside the call, and the call's start is the nearest this log can tell."""
    stamp = response.active_faults.onset[spec.resolve_joint(joint).index]
    onset = stamp.sec + stamp.nanosec * 1e-9 - start_wall
    return onset if called - 0.05 <= onset <= answered + 0.05 else called


def status_line(elapsed: float, odom: Odometry | None, estimate: JointStatusEstimate | None, diagnostics) -> str:
    parts = [f"t={elapsed:4.1f} s"]
    if odom is not None:
        p = odom.pose.pose.position
        parts.append(f"x {p.x:5.2f} m  vx {odom.twist.twist.linear.x:5.2f} m/s  height {p.z:.2f} m")
    if estimate is not None:
        parts.append(f"estimator: {estimate.impaired_joint or 'normal'} ({estimate.confidence:.2f})")
    values = latest_diagnostics(diagnostics, "policy_node")
    if values is not None:
        parts.append(f"policy {values['state']}")
    return "  ".join(parts)


def short_summary(summary: dict) -> str:
    """The demo's few lines: distance, RMSE before/after, fell or not, diagnosis, bag, plot. Times are on the live
    log's clock, from the first walking command (the bag's first /cmd_vel), where the report's count from the
    start of the recording."""
    from impaired_loco_recording.trial_report import SETTLE_S, reference

    origin = summary["first_command_s"]
    if origin is None:
        origin, clock = 0.0, f"s from the start of the {summary['duration_s']:.1f} s recording: no command in it"
    else:
        clock = (f"s from the first walking command, as the log's t; the {summary['duration_s']:.1f} s recording "
                 f"and its plot begin {origin:.1f} s before it")

    def at(time_s: float) -> str:
        return f"{time_s - origin:.1f} s"

    if summary["first_up_s"] is None:
        start = "down the whole time: it never stood up"
    elif summary["started_down"]:
        up = summary["first_up_s"]
        start = (f"lying on the floor; up {origin - up:.1f} s before the first command" if up <= origin
                 else f"lying on the floor; up at {at(up)}")
    else:
        start = "standing"
    falls = summary["falls"]
    fell = f"YES, {falls} time{'s' if falls > 1 else ''}, first at {at(summary['first_fall_s'])}" if falls else "no"
    lines = [
        f"demo summary (times in {clock}):",
        f"  start             {start}",
        f"  distance walked   {summary['distance_m']:.2f} m (path of the trunk over the recording)",
        f"  fell              {fell}",
    ]

    def num(value: float | None) -> str:
        return "n/a" if value is None else f"{value:.3f} m/s"

    for f in summary["faults"]:
        lines.append(f"  {f['joint']} {f['mode']} at {at(f['onset_s'])}: "
                     f"RMSE before {num(f['rmse_vx_before'])}, after {num(f['rmse_vx_after'])}")
        if f["diagnosis"] is None:
            lines.append("  estimator says    nothing (no /joint_status: the bundle has no estimator)")
        else:
            verdict = "correct" if f["diagnosis_correct"] else f"wrong, the fault is {f['joint']}"
            latency = f["detection_latency_s"]
            first = "" if latency is None else f", first right {latency:.2f} s after the onset"
            lines.append(f"  estimator says    {f['diagnosis']} ({100 * f['diagnosis_fraction']:.0f} % of the "
                         f"time after the onset{first}; {verdict})")
    if not summary["faults"]:
        lines.append(f"  RMSE              {num(summary['rmse_vx'])} (no fault injected)")
    lines.append(f"  RMSE against      {reference(summary)}, from {SETTLE_S:g} s after each command change")
    if dropped := summary.get("recorder_dropped"):
        lines.append(f"  not recorded      {sum(dropped.values())} messages: "
                     + ", ".join(f"{t} {n}" for t, n in dropped.items()))
    lines += [f"  bag               {summary['bag']}", f"  plot              {summary['plot']}"]
    return "\n".join(lines)


def missing_bundle_hint() -> str:
    """What to run instead of a bundle that is not there: the shipped default, or how to make one."""
    if (POLICIES_DIR / DEFAULT_POLICY).is_dir():
        return f"  leave --policy out for the shipped, trained {DEFAULT_POLICY}, or give one of the bundles above"
    return (f"  the default bundle {DEFAULT_POLICY}, which the repository ships, is missing from {POLICIES_DIR}; "
            "make train makes one. To check the plumbing, an untrained bundle:\n"
            "    python -m impaired_loco.train.export /tmp/random_bundle\n"
            "    make demo ARGS='--policy /tmp/random_bundle'  (it falls: the run shows the pipeline, not the walking)")


def run_demo(args: argparse.Namespace, fault: FaultSpec | None) -> int:
    from impaired_loco_recording import trial_report

    try:
        bundle = resolve_bundle_path(args.policy)
    except BundleError as exc:
        print(f"demo: {exc}\n{missing_bundle_hint()}", file=sys.stderr)
        return 2
    interrupt_on_signals()
    out = args.out / datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
    bag = out / "bag"
    rt = REALTIME_PRIORITY if args.realtime and realtime_available() else 0
    if args.realtime and not rt:
        print("demo: real-time priority not allowed here (needs root or CAP_SYS_NICE); running without it, "
              "timing may suffer on a busy machine")
    # This process discovers like its children: this host only (isolated_env sets the same for them).
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    client = GraphClient.on_free_domain("demo")
    group = ProcessGroup(env=isolated_env(client.domain_id), log_dir=out / "logs")
    print(f"demo: ROS_DOMAIN_ID {client.domain_id}, policy {bundle}, logs in {out / 'logs'}")
    try:
        group.start(NodeSpec("go1_sim_bridge", "sim_bridge_node", "sim_bridge.yaml", realtime_priority=rt))
        group.start(NodeSpec("impaired_loco_controller", "fault_manager", "fault_manager.yaml"))
        # /robot_description and /tf into the bag: it opens with the robot in 3D in Foxglove or RViz.
        group.start(NodeSpec("impaired_loco_bringup", "tf_publisher", "tf_publisher.yaml"))
        group.start(NodeSpec("impaired_loco_recording", "trial_recorder", "trial_recorder.yaml",
                             {"output_dir": str(bag)}))
        # The policy node last, once the others are on the graph: discovery makes the bridge stall for a few
        # tens of ms, which is better over before the robot stands up.
        missing = client.wait_for_nodes(["sim_bridge", "fault_manager", "tf_publisher", "trial_recorder"],
                                        WALK_TIMEOUT / 3)
        if missing:
            logs = "\n".join(log_tail(r) for r in group.running)
            raise RuntimeError(f"{', '.join(missing)} did not come up\n{logs}")
        group.start(NodeSpec("impaired_loco_controller", "policy_node", "policy_node.yaml",
                             {"policy": str(bundle), "autostart": True, "realtime_priority": rt}))
        run_scenario(client, Timeline(args.speed, args.duration, args.fault_after), fault, group)
    except (RuntimeError, GraphError, LaunchError) as exc:
        print(f"demo: failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("demo: interrupted; stopping the nodes")
        return 130
    finally:
        client.close()
        # The policy first (the sim bridge then damps the motors itself), the recorder next so the bag
        # closes while the others still run, then the rest.
        codes = group.stop(["policy_node"])
        codes.update(group.stop(["trial_recorder"]))
        codes.update(group.stop())
        print("demo: stopped " + ", ".join(f"{n} ({c})" for n, c in codes.items()))
    try:
        summary = trial_report.report(bag, out / "report.png", policy=str(bundle))
    except (FileNotFoundError, ValueError) as exc:
        print(f"demo: no report: {exc}", file=sys.stderr)
        return 1
    # Not trial_report's own lines as well: they count from the start of the recording, a second clock.
    print(short_summary(summary))
    return 0


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", default=DEFAULT_POLICY, help="bundle name under policies/ or a path "
                        f"(default {DEFAULT_POLICY})")
    parser.add_argument("--fault", default="FL_calf:zero_torque", help="JOINT:MODE to inject, or none "
                        "(default FL_calf:zero_torque)")
    parser.add_argument("--fault-after", type=float, default=5.0, help="s of walking before the fault (default 5)")
    parser.add_argument("--duration", type=float, default=15.0, help="s of walking in all (default 15)")
    parser.add_argument("--speed", type=float, default=1.0, help="forward command, m/s (default 1.0)")
    parser.add_argument("--out", type=Path, default=Path("runs/demo"), help="where the bag, plot and logs go "
                        "(a time-stamped directory inside; default runs/demo)")
    parser.add_argument("--no-realtime", dest="realtime", action="store_false",
                        help="do not run the sim bridge and the policy node SCHED_FIFO even where allowed")
    parser.add_argument("--scenario-only", action="store_true", help="only the timeline, against nodes already "
                        "running in this ROS_DOMAIN_ID (launch/demo.launch.py)")
    args = parser.parse_args(argv)
    if not (args.duration > 0 and 0 <= args.fault_after < args.duration):
        parser.error("need --duration > 0 and 0 <= --fault-after < --duration")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        fault = FaultSpec.parse(args.fault)
    except ValueError as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 2
    if not args.scenario_only:
        return run_demo(args, fault)
    interrupt_on_signals()
    with GraphClient("demo_scenario") as client:
        try:
            run_scenario(client, Timeline(args.speed, args.duration, args.fault_after), fault, None)
        except (RuntimeError, GraphError) as exc:
            print(f"demo: failed: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
