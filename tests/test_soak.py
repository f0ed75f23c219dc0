"""The stack under load, the CI variants of the benchmarks: soak_bench.py's minute of walking (forward, lateral,
turning, stop-and-go) with both cores kept busy by other processes, and runtime_bench.py's 5 kHz floods on
/cmd_vel and /faults -> no forced damping, no fall, still walking.

They assert behaviour only; the timing figures of the same runs are printed, and belong to the benchmarks. A
failure names the busiest processes from before the run: a node left behind by an earlier test competes with the
stack at the same real-time priority (one did, on a development machine, and skewed a benchmark for an hour)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from host import busiest_processes  # noqa: E402
from runtime_bench import SCENARIOS, run_stack  # noqa: E402
from soak_bench import soak  # noqa: E402

from impaired_loco.policy_bundle import POLICIES_DIR  # noqa: E402
from impaired_loco_bringup.processes import REALTIME_PRIORITY, realtime_available  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def test_a_minute_of_walking_on_busy_cores_without_a_forced_damping_or_a_fall(tmp_path):
    before = busiest_processes()
    result = soak(1.0, os.cpu_count() or 2, POLICIES_DIR / "go1_fault_aware", "onnxruntime", tmp_path,
                  progress=False)
    print({k: v for k, v in result.items() if k != "meets"})
    assert "error" not in result, result["error"]
    assert result["final_state"] == "walk"
    assert result["forced_dampings"] == 0 and result["falls"] == 0 and result["falls_from_odom"] == 0, (
        before, (tmp_path / "soak" / "logs" / "policy_node.log").read_text()[-3000:])


@pytest.mark.parametrize("scenario", ["flood_cmd_vel", "flood_faults"])
def test_a_5_khz_flood_does_not_force_damping(tmp_path, scenario):
    rt = REALTIME_PRIORITY if realtime_available() else 0
    before = busiest_processes()
    result = run_stack(scenario, rt, POLICIES_DIR / "go1_fault_aware", 10.0, tmp_path, "onnxruntime",
                       load=SCENARIOS[scenario])
    print({k: v for k, v in result.items() if k != "meets"})
    assert "error" not in result, result["error"]
    assert result["final_state"] == "walk" and result["forced_dampings"] == 0 and result["falls"] == 0, (
        before, (tmp_path / scenario / "logs" / "policy_node.log").read_text()[-3000:])
    assert result["load_reached"], "the flood did not run"
