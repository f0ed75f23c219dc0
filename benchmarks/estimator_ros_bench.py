"""The estimator through the ROS stack: how often /joint_status names a joint while none is impaired.

Not a test. It walks the simulated stack (sim bridge, fault manager, recorder, policy node with autostart, as
runtime_bench does) with no fault, forward 1.0 m/s then lateral 0.3 m/s, and reads /joint_status from the bag:
the share of messages whose published diagnosis (`status`, after impaired_loco.diagnosis) names a joint, and the
share whose raw per-step argmax of `probability` does. The evaluation (make eval) measures the same on the
training env directly; tests/.../test_observation_parity.py shows both paths build the same o_t from one state.

    python benchmarks/estimator_ros_bench.py [--seconds 20] [--policy PATH] [--variant full|training]
Writes benchmarks/estimator_ros.json and prints the table. Run inside scripts/env.sh (make setup first).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from runtime_bench import run_stack  # noqa: E402

from impaired_loco.policy_bundle import POLICIES_DIR  # noqa: E402
from impaired_loco_ros.interrupts import interrupt_on_signals  # noqa: E402

OUT = Path(__file__).resolve().parent / "estimator_ros.json"
SETTLE_S = 2.0  # after the walk starts and after each command change: the gait settles, history refills
COMMANDS = {"forward 1.0": (1.0, 0.0, 0.0), "lateral 0.3": (0.0, 0.3, 0.0)}


def read_status(bag: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time s, published status, raw argmax) of every /joint_status message in the bag."""
    from rosbags.highlevel import AnyReader

    t, status, raw = [], [], []
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_status"]
        for conn, stamp, data in reader.messages(connections=conns):
            msg = reader.deserialize(data, conn.msgtype)
            t.append(stamp * 1e-9)
            status.append(int(msg.status))
            raw.append(int(np.argmax(msg.probability)))
    return np.array(t), np.array(status), np.array(raw)


def measure(name: str, command: tuple[float, float, float], seconds: float, policy: Path, work: Path) -> dict:
    result = run_stack(name, 0, policy, seconds, work, "onnxruntime", schedule=((seconds, *command),))
    t, status, raw = read_status(work / name / "bag")
    keep = t >= t[0] + SETTLE_S if len(t) else np.zeros(0, dtype=bool)
    return {"command": list(command), "messages": int(keep.sum()),
            "published_false_alarm_rate": round(float(np.mean(status[keep] != 0)), 4) if keep.any() else None,
            "raw_argmax_false_alarm_rate": round(float(np.mean(raw[keep] != 0)), 4) if keep.any() else None,
            "named": sorted({int(s) for s in status[keep] if s}), "forced_dampings": result.get("forced_dampings"),
            "error": result.get("error")}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="walking time per command")
    parser.add_argument("--policy", type=Path, default=POLICIES_DIR / "go1_fault_aware")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    interrupt_on_signals()
    rows = {}
    with tempfile.TemporaryDirectory(prefix="estimator_ros_") as tmp:
        for name, command in COMMANDS.items():
            rows[name] = measure(name.replace(" ", "_"), command, args.seconds, args.policy, Path(tmp))
            print(f"{name}: {rows[name]}", flush=True)
    report = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform()}, "policy": str(args.policy),
              "settle_s": SETTLE_S, "rows": rows, "target_false_alarm_rate": 0.01}
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
