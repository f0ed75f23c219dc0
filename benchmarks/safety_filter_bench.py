"""Cost of the safety layer's filter per 500 Hz cycle (go1_hw_bridge SafetyLayer.filter with the UDP wire's
rounding): a policy command (the common case, under the limit) and a command over it (every step and the scaling).

    python benchmarks/safety_filter_bench.py [--baseline OLD_IMPAIRED_LOCO_SAFETY_PY]

`--baseline`: a previous impaired_loco/safety.py (e.g. `git show 6de56ce:impaired_loco/safety.py > /tmp/old.py`),
timed in the same process against the current one, alternating, so that both see the same load. The clock is the
thread's CPU time: on a shared machine the wall clock measures the other processes.
Writes benchmarks/safety_filter.json.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
import timeit
from pathlib import Path

import numpy as np

from impaired_loco import robot_spec as spec
from impaired_loco import safety as current
from impaired_loco.command import JointTargets

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "ros2_ws" / "src" / "go1_hw_bridge"))

import go1_hw_bridge.safety as hw_safety  # noqa: E402
from go1_hw_bridge.safety import SafetyConfig, SafetyLayer  # noqa: E402
from go1_hw_bridge.signals import RobotState  # noqa: E402
from go1_hw_bridge.transport_udp import SdkUdpTransport  # noqa: E402

N = spec.NUM_JOINTS
CALLS, REPEATS = 5000, 7


def load(path: str):
    spec_ = importlib.util.spec_from_file_location("baseline_safety", path)
    module = importlib.util.module_from_spec(spec_)
    sys.modules["baseline_safety"] = module
    spec_.loader.exec_module(module)
    return module


def time_filter(core) -> dict[str, float]:
    """us per SafetyLayer.filter call, best of REPEATS, with `core`'s static_caps and limit_targets."""
    hw_safety.static_caps, hw_safety.limit_targets = core.static_caps, core.limit_targets
    layer = SafetyLayer(SafetyConfig(), wire=SdkUdpTransport.wire_image.__get__(object()))
    state = RobotState(0.0, spec.DEFAULT_JOINT_POS + 0.02, np.full(N, 2.0), np.zeros(N),
                       quaternion=np.array([1.0, 0.0, 0.0, 0.0]))
    cases = {
        "policy_command": JointTargets.hold(spec.DEFAULT_JOINT_POS, spec.POLICY_KP, spec.POLICY_KD),
        "over_the_limit": JointTargets(spec.DEFAULT_JOINT_POS + 1.0, np.full(N, 20.0), np.full(N, 60.0),
                                       np.full(N, 5.0), np.full(N, 10.0)),
    }
    return {name: min(timeit.repeat(lambda t=t: layer.filter(t, state), number=CALLS, repeat=REPEATS,
                                    timer=time.thread_time)) / CALLS * 1e6
            for name, t in cases.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="a previous impaired_loco/safety.py to time beside the current one")
    args = parser.parse_args()
    runs = {"current": current}
    if args.baseline:
        runs["baseline"] = load(args.baseline)
    results: dict[str, list[dict[str, float]]] = {name: [] for name in runs}
    for _ in range(5):  # alternate, so that a burst of load on the machine hits both
        for name, core in runs.items():
            results[name].append(time_filter(core))
    out = {name: {case: round(min(r[case] for r in rs), 1) for case in rs[0]} for name, rs in results.items()}
    out["unit"] = "us per SafetyLayer.filter call (thread CPU time, best of 5 x 7 x 5000)"
    print(json.dumps(out, indent=2))
    (ROOT / "benchmarks" / "safety_filter.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
