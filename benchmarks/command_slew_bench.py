"""Full-stick reversals inside the bundle's command ranges, walked in the simulator: falls with and without slew limits.

The shipped bundle (policies/go1_fault_aware, ONNX Runtime) runs in impaired_loco_controller's Controller, as the
policy node runs it, on the sim bridge's simulator (the bridge's default 'full' model), in-process and on sim time:
stand up, walk, then the stick jumps between two corners of the command ranges every `--period` s (issue 25:
(-1.0, 0.3, -0.5) <-> (1.5, -0.3, 0.0) every 2 s fell in 3 of 6 and 4 of 6 runs). Each pair of corners runs from
several gait phases (the first jump comes 0, 3, 6, ... control steps later). A run falls when the controller
damps on its tilt check or the trunk drops below FALLEN_HEIGHT.

    python benchmarks/command_slew_bench.py [--phases 3] [--reversals 4] [--period 2.0]
Writes benchmarks/command_slew.json: falls per pair with the slew rates off (one-step reversals) and at the
configured ones (ControllerConfig's defaults), and prints the figures. test_command_slew.py runs the same harness.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from go1_sim_bridge.simulator import Go1Simulator
from impaired_loco import robot_spec as spec
from impaired_loco.attitude import tilt
from impaired_loco.policy_bundle import PolicyBundle
from impaired_loco_controller.controller import Controller, ControllerConfig, Mode, Sensors, low_state_sensors

OUT = Path(__file__).resolve().parent / "command_slew.json"
BUNDLE = "go1_fault_aware"
STAND_S = 0.6  # s of the stand-up ramp (the sim starts standing: only the gains ramp in)
SETTLE_S = 2.0  # s walking at the first corner before the first reversal
FALLEN_HEIGHT = 0.15  # m: a trunk this low is on the ground, or about to be (stands at ~0.3)
UNLIMITED = dataclasses.replace(ControllerConfig(), slew_rate_vx=1e9, slew_rate_vy=1e9, slew_rate_yaw=1e9)


@dataclass(frozen=True)
class Run:
    fell: bool
    why: str  # how it fell, "" when it did not
    min_height: float  # m, lowest trunk after the first reversal
    max_tilt_deg: float


def corners(ranges: np.ndarray) -> list[tuple[float, float, float]]:
    """The 8 full-stick commands: every combination of each component's min and max."""
    return [tuple(float(v) for v in c) for c in itertools.product(*ranges.tolist())]


def run_reversals(bundle: PolicyBundle, config: ControllerConfig, a, b, reversals: int = 4, period: float = 2.0,
                  phase_steps: int = 0) -> Run:
    """Stand, walk at `a` for SETTLE_S + phase_steps control steps, then alternate b, a, b, ... every `period` s."""
    config = dataclasses.replace(config, stand_duration=STAND_S)
    sim = Go1Simulator("full", "standing", command_timeout=1.0)
    ctl = Controller(bundle, config)
    sensors = Sensors()
    schedule: list[tuple[float, np.ndarray]] = []
    min_height, max_tilt, walk_start = math.inf, 0.0, None
    while True:
        s = sim.state()
        now = sim.time
        w, x, y, z = s.quat_wxyz
        sensors = low_state_sensors(sensors, now, s.q, s.dq, True, np.array([x, y, z, w]), s.gyro, True, s.foot_force)
        if ctl.mode is Mode.PASSIVE:
            ok, message = ctl.request("stand", sensors, now)
            assert ok, message
        elif ctl.mode is Mode.STAND_UP and ctl.standing(now):
            ok, message = ctl.request("walk", sensors, now)
            assert ok, message
            walk_start = now
            first = now + SETTLE_S + phase_steps * spec.CONTROL_DT
            schedule = [(first + i * period, np.array(b if i % 2 == 0 else a)) for i in range(reversals)]
        if walk_start is not None:
            due = [c for t, c in schedule if t <= now]
            ctl.commands.update(due[-1] if due else np.array(a), now)
            if schedule and now >= schedule[0][0]:
                min_height = min(min_height, float(s.base_pos[2]))
                max_tilt = max(max_tilt, float(tilt(s.quat_wxyz)))
            if s.base_pos[2] < FALLEN_HEIGHT:
                return Run(True, f"trunk at {s.base_pos[2]:.3f} m", min_height, math.degrees(max_tilt))
            if schedule and now >= schedule[-1][0] + period:
                return Run(False, "", min_height, math.degrees(max_tilt))
        result = ctl.step(sensors, now)
        if result.mode is Mode.DAMPING:
            return Run(True, next((e.text for e in result.events if e.unsafe), "damping"), min_height,
                       math.degrees(max_tilt))
        assert sim.set_command(result.command) is None
        for _ in range(spec.CONTROL_DECIMATION):
            sim.step()


def pairs(ranges: np.ndarray) -> list[tuple[tuple, tuple]]:
    """Every unordered pair of distinct corners (28)."""
    return list(itertools.combinations(corners(ranges), 2))


def measure(bundle: PolicyBundle, config: ControllerConfig, phases: int, reversals: int, period: float) -> dict:
    out = []
    for a, b in pairs(bundle.command_ranges):
        runs = [run_reversals(bundle, config, a, b, reversals, period, phase_steps=3 * k) for k in range(phases)]
        out.append({"from": a, "to": b, "falls": sum(r.fell for r in runs), "runs": len(runs),
                    "why": [r.why for r in runs if r.fell],
                    "min_height_m": round(min(r.min_height for r in runs), 3),
                    "max_tilt_deg": round(max(r.max_tilt_deg for r in runs), 1)})
    return {"falls": sum(p["falls"] for p in out), "runs": sum(p["runs"] for p in out), "pairs": out}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--phases", type=int, default=3, help="gait phases per pair of corners")
    parser.add_argument("--reversals", type=int, default=4, help="stick jumps per run")
    parser.add_argument("--period", type=float, default=2.0, help="s between two jumps")
    args = parser.parse_args()
    bundle = PolicyBundle.load(BUNDLE, backend="onnxruntime")
    configured = ControllerConfig()
    started = time.monotonic()
    result = {
        "what": __doc__.split("\n")[0],
        "bundle": BUNDLE, "command_ranges": bundle.command_ranges.tolist(),
        "phases": args.phases, "reversals": args.reversals, "period_s": args.period,
        "unlimited": measure(bundle, UNLIMITED, args.phases, args.reversals, args.period),
        "slew_rates": {"vx": configured.slew_rate_vx, "vy": configured.slew_rate_vy, "yaw": configured.slew_rate_yaw},
        "limited": measure(bundle, configured, args.phases, args.reversals, args.period),
        "machine": platform.node(), "seconds": round(time.monotonic() - started, 1),
    }
    OUT.write_text(json.dumps(result, indent=2) + "\n")
    for key in ("unlimited", "limited"):
        print(f"{key}: {result[key]['falls']} falls in {result[key]['runs']} runs")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
