"""Soak under load: the whole simulated stack walking for minutes while other processes keep every core busy.

Not a test (tests/test_soak.py is the ~60 s variant that CI runs). It starts sim_bridge_node, fault_manager,
trial_recorder and policy_node (autostart) as runtime_bench does, plus one CPU burner per core at normal
priority (stress.py burn), and drives a cycle of commands: forward 1.0 m/s, lateral 0.3 m/s, turning 0.8 rad/s,
and stop-and-go (1.0 m/s / 0 in 2 s halves), for `--minutes`. Reported: forced dampings and falls (target 0),
holds on stale state, loop rate, jitter, state -> command latency and inference percentiles, missed deadlines,
sim RTF and rate, CPU % per node. The sim bridge and the policy node run SCHED_FIFO where allowed, as
`bringup --autostart` starts them; without that right the run says so and goes on at normal priority.

    python benchmarks/soak_bench.py [--minutes 10] [--burners N] [--policy PATH] [--backend onnxruntime]
Writes benchmarks/soak.json and prints a table. Run inside scripts/env.sh (make setup first).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from host import busiest_processes  # noqa: E402
from runtime_bench import run_stack, table  # noqa: E402

from impaired_loco.policy_bundle import BACKENDS, POLICIES_DIR  # noqa: E402
from impaired_loco_bringup.processes import REALTIME_PRIORITY, realtime_available  # noqa: E402
from impaired_loco_recording.trial_report import report  # noqa: E402
from impaired_loco_ros.interrupts import interrupt_on_signals  # noqa: E402
from rosbags.rosbag2 import ReaderError  # noqa: E402

OUT = Path(__file__).resolve().parent / "soak.json"
# (seconds, vx, vy, yaw rate): one 24 s cycle of what a teleoperator does.
SCHEDULE = (
    (6.0, 1.0, 0.0, 0.0),  # forward
    (6.0, 0.0, 0.3, 0.0),  # lateral
    (6.0, 0.0, 0.0, 0.8),  # turning
    (2.0, 1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (2.0, 1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),  # stop-and-go
)
TARGETS = {"forced_dampings": 0, "falls": 0, "falls_from_odom": 0}


def soak(minutes: float, burners: int, policy: Path, backend: str, work: Path, progress: bool = True) -> dict:
    rt = REALTIME_PRIORITY if realtime_available() else 0
    load = tuple(("burn",) for _ in range(burners))
    result = run_stack("soak", rt, policy, minutes * 60.0, work, backend, schedule=SCHEDULE, load=load,
                       progress=progress)
    result["burners"] = burners
    bag = work / "soak" / "bag"
    try:
        # A fall the tilt check does not see (a collapse on the belly) shows in the trunk height: trial_report's.
        result["falls_from_odom"] = report(bag, work / "soak_report.png")["falls"]
    except (OSError, ValueError, ReaderError) as exc:
        result["falls_from_odom"] = None
        result.setdefault("error", f"trial_report on the soak bag: {exc}")
    result["meets_soak"] = {k: result.get(k) == v for k, v in TARGETS.items()}
    if not rt:
        result["note"] = "no SCHED_FIFO permission here: the stack ran at normal priority, as the burners"
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--burners", type=int, default=os.cpu_count() or 2, help="CPU burners (default: one per core)")
    parser.add_argument("--policy", type=Path, default=POLICIES_DIR / "go1_fault_aware",
                        help="bundle (default: the shipped trained one: falls only mean something with it)")
    parser.add_argument("--backend", default="onnxruntime", choices=BACKENDS)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    interrupt_on_signals()
    busiest = busiest_processes()
    print(f"soak_bench: {args.minutes:g} min of walking with {args.burners} CPU burners ...", flush=True)
    with tempfile.TemporaryDirectory(prefix="soak_bench_") as tmp:
        result = soak(args.minutes, args.burners, args.policy, args.backend, Path(tmp))
    report = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "busiest_processes_at_start": busiest},
        "targets": TARGETS,
        "policy": str(args.policy),
        "schedule": [dict(zip(("seconds", "vx", "vy", "yaw"), entry)) for entry in SCHEDULE],
        "result": result,
    }
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(table([result]))
    if "error" in result:
        print(f"error: {result['error']}")
    print(f"forced dampings {result.get('forced_dampings')}, falls {result.get('falls')} (tilt) / "
          f"{result.get('falls_from_odom')} (trunk height) (target 0 each); "
          f"written to {args.out}")
    return 0 if all(result["meets_soak"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
