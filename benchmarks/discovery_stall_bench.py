"""A node joining the graph: how long the sends of the nodes already on it stop.

Not a test. A 250 Hz best-effort publisher (the shape of /low_state) and a subscriber run on a private domain;
then `--joins` short-lived nodes join, two at a time, as an operator's teleop, RViz or a stress flood would:
each creates a reliable publisher, waits for the subscriber, publishes 50 messages and leaves. The publisher
times each publish() call; a call over 50 ms is a stall (the policy node holds after 50 ms without state and
damps after 250 ms).

Two ways of keeping discovery on this host, for the publisher and the subscriber (the joining nodes always run
as a user's node would, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST):
  localhost      ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: rmw_fastrtps adds the shared-memory transport
  project        processes.localhost_discovery: the project's Fast DDS profile, the same discovery over UDP
                 alone (what the launcher, the demo and the tests give the stack's nodes)

    python benchmarks/discovery_stall_bench.py [--joins 40] [--configs localhost,project]
Writes benchmarks/discovery_stall.json and prints the table. Run inside scripts/env.sh (make setup first).

`--startup N`: instead, N start-ups of the whole stack per configuration, as `cli bringup --autostart` starts it
(sim bridge and policy node SCHED_FIFO where allowed, fault manager, TF, recorder, all at once): each node joins
the others. Per trial: whether the policy node walked or damped (no re-stand), and the longest gap between the
sim bridge's /low_state stamps from its first state to 1 s after the walk (a stall of the bridge's sends, or of
this process's reception; its own client discovers over UDP alone, so that it stalls nothing). The stack's
nodes in
  localhost        LOCALHOST with Fast DDS's shared memory, as before the nodes turned LOCALHOST into the profile
                   (a profile file of their own, with nothing in it, keeps them from doing so)
  localhost_shell  a LOCALHOST shell's environment, as the CLI's bringup and `ros2 launch` pass it on
  project          the project's profile, as processes.isolated_env and compose give it
Writes benchmarks/discovery_startup.json.

    python benchmarks/discovery_stall_bench.py --startup 22 [--configs localhost,localhost_shell,project]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from impaired_loco_bringup.processes import localhost_discovery
from impaired_loco_ros.interrupts import interrupt_on_signals

OUT = Path(__file__).resolve().parent / "discovery_stall.json"
STARTUP_OUT = OUT.with_name("discovery_startup.json")
WALK_TIMEOUT_S = 60.0  # from start to walking, on a loaded 2-core machine
RATE_HZ = 250.0  # the sim bridge's /low_state
STALL_S = 0.05  # the policy node's state_timeout: a longer gap makes it hold
JOIN_EVERY_S = 0.6  # two joining nodes overlap (each lives about a second)
SETTLE_S = 3.0  # for the publisher and the subscriber to discover each other before the first join
CONFIGS = ("localhost", "project")
STARTUP_CONFIGS = ("localhost", "localhost_shell", "project")
# A Fast DDS profile file that sets nothing by default: with it, a node keeps LOCALHOST's shared memory.
NEUTRAL_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles><participant profile_name="not_the_default"><rtps/></participant></profiles>
</dds>
"""


def publisher(seconds: float) -> None:
    import rclpy
    from impaired_loco_ros.qos import SENSOR_QOS
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("discovery_stall_publisher")
    pub = node.create_publisher(JointState, "/state", SENSOR_QOS)
    msg = JointState(position=[0.0] * 12)
    durations = []
    next_t = time.monotonic()
    end = next_t + seconds
    while (now := time.monotonic()) < end:
        pub.publish(msg)
        durations.append(time.monotonic() - now)
        next_t += 1.0 / RATE_HZ
        time.sleep(max(0.0, next_t - time.monotonic()))
    print(json.dumps(durations), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def subscriber(seconds: float) -> None:
    import rclpy
    from geometry_msgs.msg import Twist
    from impaired_loco_ros.qos import RELIABLE_QOS, SENSOR_QOS
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("discovery_stall_subscriber")
    node.create_subscription(JointState, "/state", lambda _: None, SENSOR_QOS)
    node.create_subscription(Twist, "/cmd", lambda _: None, RELIABLE_QOS)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()
    rclpy.try_shutdown()


def joiner() -> None:
    import rclpy
    from geometry_msgs.msg import Twist
    from impaired_loco_ros.qos import RELIABLE_QOS

    rclpy.init()
    node = rclpy.create_node(f"discovery_stall_joiner_{os.getpid()}")
    pub = node.create_publisher(Twist, "/cmd", RELIABLE_QOS)
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    for _ in range(50):
        pub.publish(Twist())
        time.sleep(0.01)
    node.destroy_node()
    rclpy.try_shutdown()


def run_config(name: str, joins: int) -> dict:
    domain = random.randint(1, 100)
    base = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    user = {k: v for k, v in base.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    user["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    stack = dict(base, **localhost_discovery(base)) if name == "project" else user
    seconds = SETTLE_S + joins * JOIN_EVERY_S + 5.0
    me = [sys.executable, __file__, "--role"]
    sub = subprocess.Popen([*me, "subscriber", "--seconds", str(seconds + 5.0)], env=stack)
    pub = subprocess.Popen([*me, "publisher", "--seconds", str(seconds)], env=stack, stdout=subprocess.PIPE, text=True)
    time.sleep(SETTLE_S)
    joiners = []
    for k in range(joins):
        joiners.append(subprocess.Popen([*me, "joiner"], env=user))
        print(f"  {name}: join {k + 1} / {joins}", end="\r", flush=True)
        time.sleep(JOIN_EVERY_S)
    for proc in joiners:
        proc.wait(timeout=30)
    out, _ = pub.communicate(timeout=seconds + 30)
    sub.wait(timeout=30)
    print()
    durations = np.array(json.loads(out.strip().splitlines()[-1]))
    stalls = durations[durations > STALL_S]
    return {
        "config": name, "joins": joins, "publishes": int(durations.size),
        "stalls_over_50ms": int(stalls.size), "stalls_over_250ms": int(np.sum(stalls > 0.25)),
        "stall_s": [round(float(s), 3) for s in stalls],
        "publish_p99_ms": round(float(np.percentile(durations, 99)) * 1e3, 3),
        "publish_max_ms": round(float(durations.max()) * 1e3, 1),
    }


def startup_trial(name: str) -> dict:
    """One start-up of the stack in configuration `name`: its outcome and the longest /low_state stamp gap."""
    from diagnostic_msgs.msg import DiagnosticArray
    from impaired_loco_interfaces.msg import LowState
    from impaired_loco_ros.qos import RELIABLE_QOS

    from impaired_loco_bringup import cli
    from impaired_loco_bringup.graph_client import GraphClient, GraphError, wait_for_walk
    from impaired_loco_bringup.processes import ProcessGroup

    domain = random.randint(1, 100)
    base = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    user = {k: v for k, v in base.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    user["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    tmp = Path(tempfile.mkdtemp(prefix="discovery_startup_"))
    (tmp / "neutral.xml").write_text(NEUTRAL_PROFILE)
    env = {"localhost": dict(user, FASTRTPS_DEFAULT_PROFILES_FILE=str(tmp / "neutral.xml")),
           "localhost_shell": user, "project": dict(base, **localhost_discovery(base))}[name]
    specs = cli.bringup_specs(argparse.Namespace(policy="go1_fault_aware", autostart=True, record=True,
                                                 out=tmp / "bag", realtime=True))
    client = GraphClient("discovery_startup", domain_id=domain)  # on the graph before the stack: not a joiner
    low = client.record(LowState, "/low_state")
    diagnostics = client.record(DiagnosticArray, "/diagnostics", RELIABLE_QOS)
    group = ProcessGroup(env=env, log_dir=tmp / "logs")
    try:
        for spec in specs:
            group.start(spec)
        try:
            wait_for_walk(diagnostics, WALK_TIMEOUT_S, group.failure)
            outcome = "walk"
            time.sleep(1.0)
        except GraphError as exc:
            outcome = f"damping: {exc}"[:300]
        stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in low.snapshot()])
    finally:
        group.stop(["policy_node"])
        group.stop()
        client.close()
        shutil.rmtree(tmp, ignore_errors=True)
    gaps = np.diff(stamps) if stamps.size > 1 else np.array([np.inf])
    return {"outcome": outcome, "low_state_max_gap_ms": round(float(gaps.max()) * 1e3, 1),
            "low_state_gaps_over_50ms": int(np.sum(gaps > STALL_S))}


def run_startups(name: str, trials: int) -> dict:
    results = []
    for k in range(trials):
        results.append(startup_trial(name))
        r = results[-1]
        print(f"  {name}: trial {k + 1} / {trials}: {r['outcome'][:60]}, longest /low_state gap "
              f"{r['low_state_max_gap_ms']} ms", flush=True)
    gaps = [r["low_state_max_gap_ms"] for r in results]
    return {
        "config": name, "trials": trials,
        "walked": sum(r["outcome"] == "walk" for r in results),
        "damped": [r["outcome"] for r in results if r["outcome"] != "walk"],
        "trials_with_gap_over_250ms": sum(g > 250.0 for g in gaps),
        "trials_with_gap_over_50ms": sum(g > STALL_S * 1e3 for g in gaps),
        "max_gap_ms_per_trial": gaps,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--joins", type=int, default=40, help="nodes that join the graph, per configuration")
    parser.add_argument("--configs", help=f"comma list of {', '.join(CONFIGS)} (default all), with --startup of "
                        f"{', '.join(STARTUP_CONFIGS)}")
    parser.add_argument("--startup", type=int, default=0, metavar="N",
                        help="N start-ups of the stack per configuration instead of the joins")
    parser.add_argument("--out", type=Path, help=f"default {OUT.name}, or {STARTUP_OUT.name} with --startup")
    parser.add_argument("--role", choices=("publisher", "subscriber", "joiner"), help=argparse.SUPPRESS)
    parser.add_argument("--seconds", type=float, default=0.0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role is not None:
        {"publisher": lambda: publisher(args.seconds), "subscriber": lambda: subscriber(args.seconds),
         "joiner": joiner}[args.role]()
        return 0
    valid = STARTUP_CONFIGS if args.startup > 0 else CONFIGS
    configs = args.configs.split(",") if args.configs else list(valid)
    if unknown := [c for c in configs if c not in valid]:
        parser.error(f"unknown configuration(s) {', '.join(unknown)}; valid: {', '.join(valid)}")
    interrupt_on_signals()
    machine = {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()}
    if args.startup > 0:
        # This process's own client over UDP alone (read with its first participant): no shared-memory stall of
        # its own in what it measures.
        os.environ.update(localhost_discovery(os.environ))
        load_before = round(os.getloadavg()[0], 2)
        results = [run_startups(name, args.startup) for name in configs]
        report = {"machine": dict(machine, load_average_1min_before=load_before,
                                  load_average_1min_after=round(os.getloadavg()[0], 2)),
                  "stall_threshold_s": STALL_S, "results": results}
        out = args.out or STARTUP_OUT
        out.write_text(json.dumps(report, indent=2) + "\n")
        for r in results:
            print(f"{r['config']:>10}: {r['walked']} of {r['trials']} walked; {r['trials_with_gap_over_250ms']} "
                  f"trials with a /low_state gap > 250 ms, {r['trials_with_gap_over_50ms']} > 50 ms")
        print(f"wrote {out}")
        return 0
    results = [run_config(name, args.joins) for name in configs]
    report = {
        "machine": dict(machine, load_average_1min=round(os.getloadavg()[0], 2)),
        "rate_hz": RATE_HZ, "stall_threshold_s": STALL_S, "results": results,
    }
    out = args.out or OUT
    out.write_text(json.dumps(report, indent=2) + "\n")
    for r in results:
        print(f"{r['config']:>10}: {r['joins']} joins, {r['stalls_over_50ms']} stalls > 50 ms "
              f"({r['stalls_over_250ms']} > 250 ms), longest {r['publish_max_ms']} ms, "
              f"publish p99 {r['publish_p99_ms']} ms")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
