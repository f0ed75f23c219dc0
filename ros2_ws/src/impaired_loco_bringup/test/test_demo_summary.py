"""The demo's summary without running it: one clock with the live log (test_processes has its other unit
tests)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from impaired_loco import robot_spec as spec
from impaired_loco_bringup import demo


def _summary(**changes) -> dict:
    """A trial_report summary: recording from 0, up at 6.1 s, walking commanded from 8.2 s, the fault at 13.2 s."""
    summary = {
        "duration_s": 18.6, "first_command_s": 8.2, "first_up_s": 6.1, "started_down": True, "falls": 1,
        "first_fall_s": 16.0, "distance_m": 10.12, "rmse_vx": 0.05, "command_range_vx": [-1.0, 1.5],
        "command_ranges_from": "bundle go1_fault_aware", "recorder_dropped": {}, "bag": "b", "plot": "p.png",
        "faults": [{"joint": "FL_calf", "mode": "zero_torque", "onset_s": 13.2, "rmse_vx_before": 0.046,
                    "rmse_vx_after": 0.054, "diagnosis": "FL_calf", "diagnosis_fraction": 0.96,
                    "diagnosis_correct": True, "detection_latency_s": 0.225}],
    }
    summary.update(changes)
    return summary


def test_the_summary_counts_from_the_first_command_as_the_live_log_does():
    """The live log's t is s since the first command: its injection at t = 5.0 s is the summary's 5.0 s (before,
    the summary counted from the start of the recording: 13.2 s)."""
    text = demo.short_summary(_summary())
    assert "times in s from the first walking command, as the log's t" in text
    assert "FL_calf zero_torque at 5.0 s: RMSE before 0.046 m/s, after 0.054 m/s" in text
    assert "up 2.1 s before the first command" in text and "first at 7.8 s" in text
    assert "13.2" not in text
    assert "clamped to [-1, 1.5] m/s as the policy node does (bundle go1_fault_aware)" in text


def test_without_a_command_the_summary_says_which_clock():
    text = demo.short_summary(_summary(first_command_s=None, faults=[], falls=0))
    assert "times in s from the start of the 18.6 s recording: no command in it" in text
    assert "up at 6.1 s" in text


def test_the_live_log_times_the_fault_by_its_stamped_onset():
    """The fault manager stamps the onset while it serves the call: the live log shows that stamp, as the summary
    does, not the time the call was made (0.2 s earlier on a loaded machine)."""
    onsets = [SimpleNamespace(sec=0, nanosec=0) for _ in range(spec.NUM_JOINTS)]
    onsets[spec.resolve_joint("FL_calf").index] = SimpleNamespace(sec=1005, nanosec=200_000_000)
    response = SimpleNamespace(active_faults=SimpleNamespace(onset=onsets))
    assert demo.onset_since(response, "FL_calf", 1000.0, called=5.0, answered=5.3) == pytest.approx(5.2)
    # A stamp on another clock (sim time) is not within the call: the call's start is shown.
    onsets[spec.resolve_joint("FL_calf").index] = SimpleNamespace(sec=12, nanosec=0)
    assert demo.onset_since(response, "FL_calf", 1000.0, called=5.0, answered=5.3) == 5.0
