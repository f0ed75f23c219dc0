"""Soak under load, the CI variant of benchmarks/soak_bench.py: about a minute of walking (forward, lateral,
turning, stop-and-go) with both cores kept busy by other processes -> no forced damping, no fall.

It asserts behaviour only; the timing figures of the same run are printed, and belong to the benchmark."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from soak_bench import soak  # noqa: E402

from impaired_loco.policy_bundle import POLICIES_DIR  # noqa: E402

pytestmark = pytest.mark.integration


def test_a_minute_of_walking_on_busy_cores_without_a_forced_damping_or_a_fall(tmp_path):
    result = soak(1.0, os.cpu_count() or 2, POLICIES_DIR / "go1_fault_aware", "onnxruntime", tmp_path,
                  progress=False)
    print({k: v for k, v in result.items() if k != "meets"})
    assert "error" not in result, result["error"]
    assert result["final_state"] == "walk"
    assert result["forced_dampings"] == 0 and result["falls"] == 0 and result["falls_from_odom"] == 0, (
        (tmp_path / "soak" / "logs" / "policy_node.log").read_text()[-3000:])
