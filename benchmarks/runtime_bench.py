"""Benchmark of the runtime: sim bridge + policy node + trial recorder running together, the policy walking.

Not a test: it measures and reports. For each configuration it starts sim_bridge_node, fault_manager,
trial_recorder and policy_node (autostart, a bundle of the shipped shape) as processes on a private ROS graph,
waits until the policy walks, commands 1.0 m/s through /cmd_vel for `--seconds`, and stops everything. A
scenario adds load over the walk: `flood_cmd_vel` / `flood_faults` publish 5 kHz on /cmd_vel or /faults
(stress.py; targets then: loop >= 49.5 Hz, no forced damping, sim bridge >= 99 % of its rate). Measured:

* inference time (estimator + policy, one `PolicyBundle.act` call) p50/p99, from the policy node's per-step
  timing log (parameter `timing_log`: every step's wake-up, period, state age, inference, latency);
* 50 Hz loop period jitter |period - 20 ms| p99, and missed deadlines;
* latency from the receipt of the joint state a step used to the publication of that step's command, p99, and
  its parts: the state's age when the step starts, and the step itself (`step_*`; `step_overhead_*` is the step
  less inference: the Python around the network), the profile that says where a missed target goes;
* the sim's real-time factor: sim time advanced / wall time, from the sim bridge's /diagnostics over the
  walking window, and its physics steps (= /low_state messages) as a fraction of 250 Hz;
* CPU % of one core per node over the walking window (/proc), and from the policy node's log the holds on
  stale state, forced dampings and falls.
Targets: inference p99 <= 1 ms, jitter p99 <= 0.5 ms, latency p99 <= 2 ms, RTF >= 0.99.

Configurations: `sched_fifo` (sim bridge and policy node SCHED_FIFO, as on a robot; needs root or
CAP_SYS_NICE, else skipped and said so) and `normal` (default scheduling). The timing depends on the
network's shape, not its weights, so an untrained bundle of the shipped shape is the default.

    python benchmarks/runtime_bench.py [--seconds 30] [--configs sched_fifo,normal] [--policy PATH]
                                       [--backends torchscript,onnxruntime] [--scenarios walk,flood_cmd_vel]
Writes benchmarks/runtime.json and prints a table. Run inside scripts/env.sh (make setup first).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist

from impaired_loco import robot_spec as spec
from impaired_loco.policy_bundle import BACKENDS
from impaired_loco.train.export import export_random_bundle
from impaired_loco_bringup.graph_client import (
    GraphClient,
    GraphError,
    diagnostic_values,
    latest_diagnostics,
    wait_for_walk,
    wait_until,
)
from impaired_loco_bringup.processes import (
    REALTIME_PRIORITY,
    NodeSpec,
    ProcessGroup,
    isolated_env,
    log_tail,
    realtime_available,
)
from impaired_loco_ros.interrupts import interrupt_on_signals
from impaired_loco_ros.qos import RELIABLE_QOS
from host import busiest_processes, cpu_seconds  # this script's own directory
from stress import STARTED as LOAD_STARTED

OUT = Path(__file__).resolve().parent / "runtime.json"
TARGETS = {"inference_p99_ms": 1.0, "jitter_p99_ms": 0.5, "latency_p99_ms": 2.0, "rtf": 0.99}
WALK_TIMEOUT = 90.0  # s for start-up, stand-up and the first walk step
LOAD_TIMEOUT = 60.0  # s for a load process to import rclpy, discover the stack and start


def timing_summary(csv_path: Path) -> dict:
    """Percentiles of the policy node's per-step timing log over its walking steps."""
    with csv_path.open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["mode"] == "walk"]
    if len(rows) < 2:
        raise RuntimeError(f"only {len(rows)} walking steps in {csv_path}")

    def col(name: str) -> np.ndarray:
        values = np.array([float(r[name]) for r in rows])
        return values[np.isfinite(values)]

    jitter = np.abs(col("period")[1:] - spec.CONTROL_DT)  # the first walk step's period spans the switch

    def ms(values: np.ndarray, q: float) -> float:
        return round(float(np.percentile(values, q)) * 1e3, 3)

    woke = col("woke")
    # Where the latency goes, per step: waiting for the step (state age at its start), then the step itself
    # (inputs, observation, inference, command message, publish); its part outside inference is Python overhead.
    fresh = [r for r in rows if r.get("held", "0") == "0"]
    latency, age, inference = (np.array([float(r[k]) for r in fresh]) for k in ("latency", "state_age", "inference"))
    ok = np.isfinite(latency) & np.isfinite(age) & np.isfinite(inference)
    step, overhead = (latency - age)[ok], (latency - age - inference)[ok]
    return {
        "step_p50_ms": ms(step, 50), "step_p99_ms": ms(step, 99),
        "step_overhead_p50_ms": ms(overhead, 50), "step_overhead_p99_ms": ms(overhead, 99),
        "walk_steps": len(rows),
        "loop_rate_hz": round((len(woke) - 1) / (woke[-1] - woke[0]), 3),
        "inference_p50_ms": ms(col("inference"), 50), "inference_p99_ms": ms(col("inference"), 99),
        "jitter_p50_ms": ms(jitter, 50), "jitter_p99_ms": ms(jitter, 99), "jitter_max_ms": ms(jitter, 100),
        "latency_p50_ms": ms(col("latency"), 50), "latency_p99_ms": ms(col("latency"), 99),
        "state_age_p50_ms": ms(col("state_age"), 50), "state_age_p99_ms": ms(col("state_age"), 99),
        "missed_deadlines": int(col("missed").sum()),
        "held_steps": int(col("held").sum()) if "held" in rows[0] else None,  # None: a node from before holds
    }


def log_counts(log: str) -> dict:
    """What the policy node's log says happened: holds, forced dampings, falls (controller.py's wording)."""
    lines = log.splitlines()
    return {
        "holds": sum("holding the last command" in line for line in lines),
        "forced_dampings": sum("-> damping" in line and "requested" not in line for line in lines),
        "falls": sum("fallen" in line for line in lines),
    }


# (seconds, vx, vy, yaw rate): the command schedule of a plain walk.
WALK_FORWARD = ((1.0, 1.0, 0.0, 0.0),)
# Scenario name -> extra load started once the policy walks: stress.py arguments, one process each.
SCENARIOS: dict[str, tuple[tuple[str, ...], ...]] = {
    "walk": (),
    "flood_cmd_vel": (("flood", "--topic", "/cmd_vel", "--rate", "5000"),),
    "flood_faults": (("flood", "--topic", "/faults", "--rate", "5000"),),
}
STRESS = Path(__file__).resolve().parent / "stress.py"
NODES = ("sim_bridge_node", "policy_node", "trial_recorder", "fault_manager")


def load_lines(run_dir: Path, prefix: str) -> list[str]:
    """The lines of the run's load processes' logs that start with `prefix`."""
    return [line for log in sorted((run_dir / "logs").glob("load_*.log"))
            for line in log.read_text().splitlines() if line.startswith(prefix)]


def run_stack(name: str, rt: int, policy: Path, seconds: float, work: Path, backend: str,
              schedule: tuple[tuple[float, float, float, float], ...] = WALK_FORWARD,
              load: tuple[tuple[str, ...], ...] = (), progress: bool = False) -> dict:
    """Sim bridge, fault manager, recorder and policy node (autostart) walking for `seconds`, the command
    cycling through `schedule` (each entry held for its seconds), with `load` (stress.py processes) running over
    the walking window. A run that fails (the policy never walks, a node dies) is reported, not raised."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    client = GraphClient.on_free_domain("runtime_bench")
    group = ProcessGroup(env=isolated_env(client.domain_id), log_dir=work / name / "logs")
    timing = work / name / "timing.csv"
    diagnostics = client.record(DiagnosticArray, "/diagnostics", RELIABLE_QOS)
    result: dict = {"config": name, "realtime_priority": rt, "inference_backend": backend, "seconds": seconds,
                    "load": [" ".join(a) for a in load], "load_average_1min_before": round(os.getloadavg()[0], 2)}
    sim: list[tuple[float, float, float]] = []
    try:
        group.start(NodeSpec("go1_sim_bridge", "sim_bridge_node", "sim_bridge.yaml", realtime_priority=rt))
        group.start(NodeSpec("impaired_loco_controller", "fault_manager", "fault_manager.yaml"))
        group.start(NodeSpec("impaired_loco_recording", "trial_recorder", "trial_recorder.yaml",
                             {"output_dir": str(work / name / "bag")}))
        if missing := client.wait_for_nodes(["sim_bridge", "trial_recorder", "fault_manager"], 30.0):
            raise RuntimeError(f"{missing} did not start")
        group.start(NodeSpec("impaired_loco_controller", "policy_node", "policy_node.yaml",
                             {"policy": str(policy), "inference_backend": backend, "autostart": True,
                              "realtime_priority": rt, "timing_log": str(timing)}))
        try:
            wait_for_walk(diagnostics, WALK_TIMEOUT, group.failure)
        except GraphError as exc:
            policy_log = next((log_tail(r, 5) for r in group.running if r.spec_name == "policy_node"), "")
            raise RuntimeError(f"{exc}\n{policy_log}") from None
        for k, args in enumerate(load):
            group.start([sys.executable, str(STRESS), *args, "--seconds", str(seconds)], name=f"load_{k}_{args[0]}")
        if load and not wait_until(lambda: len(load_lines(work / name, LOAD_STARTED)) == len(load), LOAD_TIMEOUT):
            raise RuntimeError(f"the load did not start within {LOAD_TIMEOUT:.0f} s: "
                               f"{load_lines(work / name, LOAD_STARTED)}")
        pids = {r.spec_name: r.process.pid for r in group.running if r.spec_name in NODES}
        cpu_start = {n: cpu_seconds(pid) for n, pid in pids.items()}
        cmd = client.publisher(Twist, "/cmd_vel")
        msg = Twist()
        start = time.perf_counter()
        last_print = start
        while (now := time.perf_counter()) - start < seconds:
            phase = (now - start) % sum(entry[0] for entry in schedule)
            for duration, vx, vy, yaw in schedule:
                if phase < duration:
                    break
                phase -= duration
            msg.linear.x, msg.linear.y, msg.angular.z = vx, vy, yaw
            cmd.publish(msg)
            if progress and now - last_print >= 60.0:
                last_print = now
                state = (latest_diagnostics(diagnostics, "policy_node") or {}).get("state")
                print(f"  {now - start:.0f} / {seconds:.0f} s, policy {state}", flush=True)
            time.sleep(0.1)
        end = time.perf_counter()
        result["cpu_percent"] = {n: round(100.0 * (cpu_seconds(pid) - cpu_start[n]) / (end - start), 1)
                                 for n, pid in pids.items()}
        values = [(t, diagnostic_values(m, "sim_bridge")) for t, m in diagnostics.snapshot()]
        sim = [(t, float(v["sim_time"]), float(v["steps"])) for t, v in values
               if v is not None and start <= t <= end]
        result["final_state"] = (latest_diagnostics(diagnostics, "policy_node") or {}).get("state")
    except RuntimeError as exc:
        result["error"] = str(exc)
    finally:
        client.close()
        group.stop(["policy_node"])  # SIGINT: the node writes its timing log on the way out
        group.stop()
    result["load_average_1min_after"] = round(os.getloadavg()[0], 2)
    if len(sim) >= 2:
        (t0, s0, n0), (t1, s1, n1) = sim[0], sim[-1]
        result["rtf"] = round((s1 - s0) / (t1 - t0), 4)
        # Each physics step publishes one /low_state: the bridge's rate as a fraction of its 250 Hz.
        result["sim_rate_fraction"] = round((n1 - n0) * spec.PHYSICS_DT / (t1 - t0), 4)
    # What the load processes reached (a flood prints its rate): a flood that fell short measured less.
    result["load_reached"] = load_lines(work / name, "flood ")
    policy_log = work / name / "logs" / "policy_node.log"
    if policy_log.exists():
        result.update(log_counts(policy_log.read_text()))
    try:
        result.update(timing_summary(timing))
    except (OSError, RuntimeError) as exc:
        result.setdefault("error", str(exc))
    result["meets"] = {k: (None if k not in result else result[k] >= v if k == "rtf" else result[k] <= v)
                       for k, v in TARGETS.items()}
    return result


def table(results: list[dict]) -> str:
    keys = ["loop_rate_hz", "inference_p50_ms", "inference_p99_ms", "jitter_p99_ms", "jitter_max_ms",
            "latency_p50_ms", "latency_p99_ms", "state_age_p50_ms", "state_age_p99_ms", "step_p99_ms",
            "step_overhead_p99_ms", "missed_deadlines", "held_steps", "holds",
            "forced_dampings", "falls", "rtf", "sim_rate_fraction"]
    width = max(len(k) for k in keys) + 2
    lines = ["".ljust(width) + "".join(r["config"].rjust(14) for r in results) + "   target",
             "backend".ljust(width) + "".join(r["inference_backend"].rjust(14) for r in results),
             "scenario".ljust(width) + "".join(r.get("scenario", "walk")[:13].rjust(14) for r in results)]
    for k in keys:
        target = TARGETS.get(k)
        row = k.ljust(width) + "".join(str(r.get(k, "failed")).rjust(14) for r in results)
        lines.append(row + (f"   {'>=' if k == 'rtf' else '<='} {target}" if target is not None else ""))
    for node in NODES:
        lines.append(f"cpu % {node}"[:width - 1].ljust(width)
                     + "".join(str(r.get("cpu_percent", {}).get(node, "-")).rjust(14) for r in results))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="walking time measured per configuration")
    parser.add_argument("--configs", default="sched_fifo,normal", help="comma list of sched_fifo, normal")
    parser.add_argument("--policy", type=Path, help="bundle (default: an untrained one of the shipped shape)")
    parser.add_argument("--backends", default="torchscript,onnxruntime",
                        help=f"comma list of inference backends to run each configuration with: {', '.join(BACKENDS)}")
    parser.add_argument("--scenarios", default="walk",
                        help=f"comma list of {', '.join(SCENARIOS)} (floods: 5 kHz for the whole walk)")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    if unknown := [s for s in args.scenarios.split(",") if s not in SCENARIOS]:
        parser.error(f"unknown scenario(s) {', '.join(unknown)}; valid: {', '.join(SCENARIOS)}")
    backends = args.backends.split(",")
    if unknown := [b for b in backends if b not in BACKENDS]:
        parser.error(f"unknown backend(s) {', '.join(unknown)}; valid: {', '.join(BACKENDS)}")
    interrupt_on_signals()
    rt_ok = realtime_available()
    busiest = busiest_processes()
    results, skipped = [], []
    with tempfile.TemporaryDirectory(prefix="runtime_bench_") as tmp:
        work = Path(tmp)
        policy = args.policy or export_random_bundle(work / "bundle")
        for name in args.configs.split(","):
            if name == "sched_fifo" and not rt_ok:
                skipped.append("sched_fifo: no permission for SCHED_FIFO here (needs root or CAP_SYS_NICE)")
                continue
            for backend in backends:
                print(f"runtime_bench: {name}, {backend}, {args.seconds:.0f} s of walking ...", flush=True)
                for scenario in args.scenarios.split(","):
                    print(f"  scenario {scenario}", flush=True)
                    result = run_stack(name, REALTIME_PRIORITY if name == "sched_fifo" else 0, policy,
                                       args.seconds, work / backend / scenario, backend, load=SCENARIOS[scenario])
                    results.append({"scenario": scenario, **result})
    report = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "note": "shared with whatever else runs: see load averages and busiest_processes_at_start",
                    "busiest_processes_at_start": busiest},
        "targets": TARGETS,
        "policy": "untrained bundle of the shipped shape" if args.policy is None else str(args.policy),
        "results": results,
        "skipped": skipped,
    }
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(table(results))
    for r in results:
        if "error" in r:
            print(f"{r['config']}: {r['error']}")
    for s in skipped:
        print(f"skipped {s}")
    print(f"written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
