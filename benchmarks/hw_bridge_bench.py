"""Benchmark of go1_hw_bridge's 500 Hz loop: go1_emulator + hw_bridge_node + a policy-like publisher at 50 Hz.

Not a test: it measures and reports. For each configuration it starts the emulator (the robot side of the UDP
protocol) and the bridge as processes, stands the robot up, hands over to a 50 Hz /joint_commands publisher in
this process, and runs for `--seconds`. The bridge measures itself (its /diagnostics, with a statistics
window covering the whole run):

* loop rate and period jitter |period - 2 ms| (p99, max), wake-up lateness, overruns and skipped cycles;
* state latency: LowState read by the bridge -> /low_state (and, at loop.state_topics_rate, /joint_states,
  /imu/data, /foot_contacts) published (p50, p99);
* command latency: /joint_commands callback -> the LowCmd carrying it sent (p50, p99);
* the loop thread's own CPU time.
From outside: each process's CPU (from /proc), and /low_state delivery to a subscriber here (header stamp
-> callback, through DDS).

Configurations: `default` (config/hw_bridge.yaml: normal scheduling, sleep + 0.2 ms spin before each deadline),
`flood_5khz` (the default bridge, but the followed publisher sends valid commands at 5 kHz, a hundred times the
policy's rate: issues 9 and 25 ask the loop to keep >= 495 Hz with no LowCmd gap over 5 ms (`send_gap_max_ms`, the
longest time between two commands sent, measured by the bridge) and never damp; `published_hz` is what this
process achieved (in bursts of 50 at 100 Hz), `commands_throttled` how often the bridge waited before taking one
(it takes one per loop period and DDS keeps the newest), `mode_end` and
the timeout counters say whether it damped), `flood_5khz_fifo` (the same flood against the bridge as the robot runs
it, `sched_fifo`), `flood_5khz_robot` (the same flood against `sched_fifo_pinned`, the robot's configuration),
`no_spin` (sleep only: what the spin costs and buys), `sched_fifo` (all bridge threads SCHED_FIFO 80, as on the
robot), `sched_fifo_pinned` (the same on CPU 1, with the emulator and this harness on CPU 0: the bridge on a core
of its own, as docs/real_go1.md advises for the robot's computer). Without the permission for it, `sched_fifo` runs normally: the bridge says so in /diagnostics `realtime`,
recorded here.

    python benchmarks/hw_bridge_bench.py [--seconds 15] [--configs default,no_spin,sched_fifo]
Writes benchmarks/hw_bridge.json and prints a table. Run inside scripts/env.sh (make setup first).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from impaired_loco_bringup.graph_client import call_with_retries
from impaired_loco_bringup.processes import REALTIME_PRIORITY, localhost_discovery, realtime_available
from impaired_loco_interfaces.msg import JointCommand, LowState
from impaired_loco_ros.qos import RELIABLE_QOS, SENSOR_QOS
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import Trigger

from go1_hw_bridge.loop import set_cpu_affinity
from host import busiest_processes, cpu_seconds  # this script's own directory

from impaired_loco import robot_spec as spec
from impaired_loco.threads import for_each_thread

OUT = Path(__file__).resolve().parent / "hw_bridge.json"
CONFIGS: dict[str, list[str]] = {
    "default": [],  # config/hw_bridge.yaml: normal scheduling, 0.2 ms spin, tool topics at 50 Hz
    "all_topics": ["loop.state_topics_rate:=0.0"],  # before issue 10: /joint_states, /imu/data, /foot_contacts each state
    "no_spin": ["loop.spin_s:=0.0"],
    "sched_fifo": ["loop.realtime_priority:=80"],  # what docs/real_go1.md sets on the robot
    # ... on a core of its own: the emulator (the robot's board, not the bridge's computer) and this harness (the
    # policy node) on the other core, as on the robot's 4-core computer with the bridge on an isolated core.
    "sched_fifo_pinned": ["loop.realtime_priority:=80", "loop.cpu:=1"],
    "flood_5khz": [],
    "flood_5khz_fifo": ["loop.realtime_priority:=80"],
    "flood_5khz_robot": ["loop.realtime_priority:=80", "loop.cpu:=1"],  # the flood against sched_fifo_pinned
}
# Ticks per second of the command publisher; others: the policy's 50 Hz.
PUBLISH_HZ: dict[str, float] = {"flood_5khz": 100.0, "flood_5khz_fifo": 100.0, "flood_5khz_robot": 100.0}
# Messages back to back at each tick: 50 x 100 Hz is the flood, which a loaded machine cannot thin out by waking the
# publisher late (at one message per tick, with a load average of 15, it sent 23-116 a second).
BURST: dict[str, int] = {"flood_5khz": 50, "flood_5khz_fifo": 50, "flood_5khz_robot": 50}
# Where the emulator and this harness run; others: any CPU.
OTHERS_CPU: dict[str, int] = {"sched_fifo_pinned": 0, "flood_5khz_robot": 0}
TARGETS = {"period_jitter_p99_ms": 0.5, "state_latency_p99_ms": 1.0, "command_latency_p99_ms": 1.0,
           "flood_5khz_rate_hz_min": 495.0, "flood_send_gap_max_ms": 5.0}


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Harness:
    """The 50 Hz command publisher, a /low_state latency probe, service calls, diagnostics."""

    def __init__(self, domain: int, publish_hz: float = 1.0 / spec.CONTROL_DT, burst: int = 1) -> None:
        self.publish_hz, self.burst = publish_hz, burst
        self.published = 0
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("hw_bridge_bench", context=self.context)
        self.pub = self.node.create_publisher(JointCommand, "/joint_commands", SENSOR_QOS)
        self.delivery: list[float] = []
        self.diagnostics: list[dict[str, str]] = []
        self.node.create_subscription(LowState, "/low_state", self._on_state, SENSOR_QOS)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, RELIABLE_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()
        self._publishing = threading.Event()
        self._publisher = threading.Thread(target=self._publish_loop, daemon=True)

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - the context goes down under the spinning thread at the end
            pass

    def _on_state(self, msg: LowState) -> None:
        now = self.node.get_clock().now().nanoseconds
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.delivery.append((now - stamp) * 1e-9)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == "hw_bridge":
                self.diagnostics.append({kv.key: kv.value for kv in status.values})

    def _publish_loop(self) -> None:
        """What the policy node sends: the standing pose with the policy's gains, at `publish_hz` on deadlines
        (a flood: a short sleep when behind, so that it neither bursts nor falls far behind)."""
        msg = JointCommand()
        msg.q = spec.DEFAULT_JOINT_POS.copy()
        msg.kp[:] = spec.POLICY_KP
        msg.kd[:] = spec.POLICY_KD
        deadline = time.monotonic()
        while self._publishing.is_set():
            for _ in range(self.burst):  # each stamped when sent: a loaded machine can stretch a burst past 100 ms
                msg.header.stamp = self.node.get_clock().now().to_msg()
                self.pub.publish(msg)
            self.published += self.burst
            deadline += 1.0 / self.publish_hz
            time.sleep(max(0.0, deadline - time.monotonic()))

    def start_publishing(self) -> None:
        self._publishing.set()
        self._publisher.start()

    def stop_publishing(self) -> None:
        self._publishing.clear()
        self._publisher.join(1.0)

    def call(self, service: str, timeout: float = 15.0) -> Trigger.Response:
        client = self.node.create_client(Trigger, service)
        if not client.wait_for_service(timeout_sec=timeout):
            raise RuntimeError(f"{service} not available")
        time.sleep(0.5)  # let the response path match (FastDDS)
        answer = call_with_retries(client, Trigger.Request(), timeout, attempts=1)
        if answer is None:
            raise RuntimeError(f"{service} did not answer")
        return answer

    def latest_diag(self, after: int = 0, timeout: float = 5.0) -> dict[str, str]:
        start = time.monotonic()
        while len(self.diagnostics) <= after:
            if time.monotonic() - start > timeout:
                raise RuntimeError("no hw_bridge diagnostics")
            time.sleep(0.05)
        return self.diagnostics[-1]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def run_config(name: str, params: list[str], seconds: float) -> dict[str, object]:
    """One configuration; `name` also picks the command rate (PUBLISH_HZ)."""
    robot_port, local_port, domain = free_port(), free_port(), random.randint(1, 200)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.update(localhost_discovery(env))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    others = OTHERS_CPU.get(name)
    everywhere = os.sched_getaffinity(0)
    if others is not None:
        set_cpu_affinity(others)  # before the harness's DDS threads start: they inherit it
    # The emulator is the robot's board: SCHED_FIFO where this user may (as the tests run it), else a loaded
    # machine slows its physics and the stand-up never reaches the pose (a load average of 13 did).
    chrt = ["chrt", "--fifo", str(REALTIME_PRIORITY)] if realtime_available() else []
    emulator = subprocess.Popen(chrt + [sys.executable, "-m", "go1_hw_bridge.go1_emulator", "--port", str(robot_port)],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                preexec_fn=None if others is None else lambda: os.sched_setaffinity(0, {others}))
    emulator.stdout.readline()
    window = int(seconds * 1.0 / spec.LOWLEVEL_DT) + 500  # the whole run in one statistics window
    args = [sys.executable, "-m", "go1_hw_bridge.hw_bridge_node", "--ros-args", "-p", "udp.robot_ip:=127.0.0.1",
            "-p", f"udp.robot_port:={robot_port}", "-p", f"udp.local_port:={local_port}",
            "-p", f"loop.stats_window:={window}"]
    for param in params:
        args += ["-p", param]
    bridge = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    harness = Harness(domain, PUBLISH_HZ.get(name, 1.0 / spec.CONTROL_DT), BURST.get(name, 1))
    try:
        if not harness.call("/hw_bridge/stand_up").success:
            raise RuntimeError("stand_up refused")
        time.sleep(3.0)
        harness.start_publishing()
        time.sleep(0.5)
        response = harness.call("/hw_bridge/enable_commands")
        if not response.success:
            diag = harness.diagnostics[-1] if harness.diagnostics else {}
            raise RuntimeError(f"enable_commands refused: {response.message} (mode {diag.get('mode')}, last event: "
                               f"{diag.get('last_event')}; last state refusal: {diag.get('last_state_refusal')})")
        harness.delivery.clear()
        cpu0 = {"bridge": cpu_seconds(bridge.pid), "emulator": cpu_seconds(emulator.pid)}
        t0, load0 = time.monotonic(), os.getloadavg()[0]
        seen = len(harness.diagnostics)
        published0 = harness.published
        time.sleep(seconds)
        wall = time.monotonic() - t0
        published_hz = (harness.published - published0) / wall
        cpu = {k: (cpu_seconds(p.pid) - cpu0[k]) / wall for k, p in (("bridge", bridge), ("emulator", emulator))}
        diag = harness.latest_diag(after=seen)
        harness.stop_publishing()
    finally:
        harness.close()
        for_each_thread(lambda tid: os.sched_setaffinity(tid, everywhere))
        for proc in (bridge, emulator):
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
    delivery = np.array(harness.delivery)
    keys = ("rate_hz", "period_jitter_p99_ms", "period_jitter_max_ms", "lateness_p99_ms", "cycle_time_p99_ms",
            "state_latency_p50_ms", "state_latency_p99_ms", "command_latency_p50_ms", "command_latency_p99_ms",
            "overruns", "skipped_cycles", "cpu_fraction", "mode", "express_cycles", "cycles", "realtime", "cpu",
            "command_timeouts", "state_timeouts", "commands_received", "send_gap_p99_ms", "send_gap_max_ms",
            "commands_throttled")
    result: dict[str, object] = {k: diag.get(k) for k in keys}
    for k, v in result.items():
        try:
            result[k] = float(v)
        except (TypeError, ValueError):
            pass
    result.update({
        "config": name, "params": params, "seconds": wall, "published_hz": published_hz, "mode_end": diag.get("mode"),
        "last_event": diag.get("last_event"),
        "bridge_process_cpu": cpu["bridge"], "emulator_process_cpu": cpu["emulator"],
        "low_state_delivery_p50_ms": float(np.percentile(delivery, 50) * 1e3) if delivery.size else None,
        "low_state_delivery_p99_ms": float(np.percentile(delivery, 99) * 1e3) if delivery.size else None,
        "low_state_received_hz": delivery.size / wall, "load_average_1min_start": load0,
        "load_average_1min_end": os.getloadavg()[0],
    })
    return result


def table(results: list[dict[str, object]]) -> str:
    rows = [
        ("loop rate (Hz)", "rate_hz", None), ("period jitter p99 (ms)", "period_jitter_p99_ms", 0.5),
        ("period jitter max (ms)", "period_jitter_max_ms", None), ("wake lateness p99 (ms)", "lateness_p99_ms", None),
        ("cycle work p99 (ms)", "cycle_time_p99_ms", None), ("overruns", "overruns", None),
        ("skipped cycles", "skipped_cycles", None),
        ("state in -> publish p50 (ms)", "state_latency_p50_ms", None),
        ("state in -> publish p99 (ms)", "state_latency_p99_ms", 1.0),
        ("command in -> packet out p50 (ms)", "command_latency_p50_ms", None),
        ("command in -> packet out p99 (ms)", "command_latency_p99_ms", 1.0),
        ("LowCmd gap p99 (ms)", "send_gap_p99_ms", None), ("LowCmd gap max (ms)", "send_gap_max_ms", 5.0),
        ("/low_state to subscriber p99 (ms)", "low_state_delivery_p99_ms", None),
        ("loop thread CPU (core)", "cpu_fraction", None), ("bridge process CPU (core)", "bridge_process_cpu", None),
        ("emulator process CPU (core)", "emulator_process_cpu", None),
        ("load average (1 min)", "load_average_1min_end", None), ("real-time scheduling", "realtime", None),
        ("bridge CPU", "cpu", None),
        ("commands published (Hz)", "published_hz", None),
        ("commands waited for (throttled)", "commands_throttled", None),
        ("mode at the end", "mode_end", None),
        ("command timeouts (damping)", "command_timeouts", None),
    ]
    width = 38
    lines = [f"{'':{width}}" + "".join(f" {r['config']:>14}" for r in results) + "   target"]
    for label, key, target in rows:
        cells = "".join(f" {r[key]:>14.3f}" if isinstance(r.get(key), float) else f" {str(r.get(key)):>14}"
                        for r in results)
        lines.append(f"{label:{width}}{cells}   {'<= ' + str(target) if target else ''}")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=15.0, help="measured seconds per configuration")
    ap.add_argument("--configs", default=",".join(CONFIGS), help=f"comma-separated subset of {', '.join(CONFIGS)}")
    args = ap.parse_args()
    names = [n for n in args.configs.split(",") if n]
    unknown = [n for n in names if n not in CONFIGS]
    if unknown:
        ap.error(f"unknown configs {unknown}; valid: {', '.join(CONFIGS)}")
    busiest = busiest_processes()
    results = []
    for name in names:
        print(f"running {name} for {args.seconds:g} s ...", flush=True)
        results.append(run_config(name, CONFIGS[name], args.seconds))
    # A subset rerun replaces its own rows and keeps the others' (each row has its load averages).
    rerun = {r["config"] for r in results}
    kept = [r for r in json.loads(OUT.read_text())["results"] if r["config"] not in rerun] if OUT.exists() else []
    report = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "note": "shared with whatever else runs (see busiest_processes and the load averages)",
                    "busiest_processes": busiest},
        "targets": TARGETS,
        "results": sorted(kept + results, key=lambda r: list(CONFIGS).index(r["config"])),
    }
    OUT.write_text(json.dumps(report, indent=2) + "\n")
    print(table(results))
    print(f"written {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
