"""Trial report maths on hand-made series (no bag, no ROS graph)."""

from types import SimpleNamespace

import numpy as np
import pytest

from impaired_loco import robot_spec as spec
from impaired_loco.policy_bundle import POLICIES_DIR
from impaired_loco_recording.trial_report import (
    SETTLE_S,
    FaultEvent,
    TrialData,
    _fault_events,
    format_summary,
    plot,
    policy_in,
    summarize,
    vx_range,
)

FL_CALF = spec.resolve_joint("FL_calf").index


def _trial(vx_after=0.3, z=None):
    """4 s at 100 Hz walking forward at 0.5 m/s as commanded (since SETTLE_S before the first sample: all of it is
    steady state); from t = 2 s the robot only makes vx_after."""
    t = np.arange(400) * 0.01
    vx = np.where(t < 2.0, 0.5, vx_after)
    x = np.concatenate([[0.0], np.cumsum(vx[:-1] * 0.01)])
    pos = np.stack([x, np.zeros_like(x), np.full_like(x, 0.28) if z is None else z], axis=1)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (t.size, 1))
    status_t = np.arange(200) * 0.02
    # Estimator: normal until 2.3 s, then FL_calf (status = motor index + 1), with one wrong guess at 3 s.
    status = np.where(status_t < 2.3, 0, FL_CALF + 1)
    status[np.argmin(np.abs(status_t - 3.0))] = 1
    return TrialData(
        duration=4.0, odom_t=t, position=pos, quat_wxyz=quat, vx=vx,
        cmd_t=np.array([-SETTLE_S]), cmd_vx=np.array([0.5]),
        faults=[FaultEvent("FL_calf", "zero_torque", onset=2.0, end=None)],
        status_t=status_t, status=status,
    )


def test_rmse_before_and_after_the_onset():
    summary = summarize(_trial())
    fault = summary["faults"][0]
    assert fault["rmse_vx_before"] == pytest.approx(0.0)
    assert fault["rmse_vx_after"] == pytest.approx(0.2)  # 0.5 commanded, 0.3 made
    assert summary["rmse_vx"] == pytest.approx(np.sqrt(0.5 * 0.2**2))  # half the samples 0.2 off


def _ramp_trial() -> TrialData:
    """8 s at 100 Hz: standing until 1 m/s is commanded at 1 s, reached at 2 s (the policy node's slew ramp);
    FL_calf fails at 5 s and the robot makes 0.8 m/s from then on; the zero command at 7 s stops it within 1 s."""
    t = np.arange(800) * 0.01
    vx = np.clip(t - 1.0, 0.0, 1.0)
    vx[t >= 5.0] = 0.8
    vx[t >= 7.0] = np.clip(0.8 - (t[t >= 7.0] - 7.0), 0.0, None)
    pos = np.stack([np.cumsum(vx) * 0.01, np.zeros_like(t), np.full_like(t, 0.28)], axis=1)
    return TrialData(
        duration=8.0, odom_t=t, position=pos, quat_wxyz=np.tile([1.0, 0.0, 0.0, 0.0], (t.size, 1)), vx=vx,
        cmd_t=np.array([1.0, 7.0]), cmd_vx=np.array([1.0, 0.0]),
        faults=[FaultEvent("FL_calf", "zero_torque", onset=5.0, end=None)],
    )


def test_the_ramp_to_a_command_is_not_tracking_error():
    """Before, the acceleration from standstill counted as error before the fault, and the stop after it: 0.291 m/s
    before and 0.291 after, where the fault costs 0.2 m/s of a tracking that was exact."""
    fault = summarize(_ramp_trial())["faults"][0]
    assert fault["rmse_vx_before"] == pytest.approx(0.0)  # 3.0-5.0 s: 1 m/s as commanded
    assert fault["rmse_vx_after"] == pytest.approx(0.2)  # 5.0-7.0 s: 0.8 m/s; the stop from 7 s on is a ramp too


def test_a_fault_during_the_ramp_has_no_before():
    data = _ramp_trial()
    data.faults = [FaultEvent("FL_calf", "zero_torque", onset=2.5, end=None)]
    fault = summarize(data)["faults"][0]
    assert fault["rmse_vx_before"] is None and "RMSE before n/a" in _text(data)


def _text(data: TrialData) -> str:
    summary = summarize(data)
    summary.update(bag="x", plot="x.png")
    return format_summary(summary)


def test_rmse_against_the_command_the_policy_node_clamped():
    """`cli cmd 5 0 0` to a bundle whose vx range ends at 1.5 m/s: the policy was given 1.5, and made it."""
    data = _trial(vx_after=1.5)
    data.cmd_vx = np.array([5.0])
    data.faults = []
    assert summarize(data)["rmse_vx"] == pytest.approx(np.sqrt(0.5 * 4.5**2 + 0.5 * 3.5**2))  # the raw command
    data.cmd_range_vx, data.ranges_from = (-1.0, 1.5), "bundle go1_fault_aware"
    summary = summarize(data)
    assert summary["rmse_vx"] == pytest.approx(np.sqrt(0.5 * 1.0**2))  # 0.5 m/s for 2 s, then 1.5 as clamped
    assert summary["command_range_vx"] == [-1.0, 1.5]
    assert "against /cmd_vel vx clamped to [-1, 1.5] m/s as the policy node does (bundle go1_fault_aware)" \
        in _text(data)


def test_the_bundle_comes_from_the_policy_nodes_diagnostics():
    status = SimpleNamespace(name="policy_node: control loop", hardware_id="go1_fault_aware")
    other = SimpleNamespace(name="sim_bridge: physics", hardware_id="sim")
    assert policy_in([(0.5, SimpleNamespace(status=[other])), (1.0, SimpleNamespace(status=[status]))]) \
        == "go1_fault_aware"
    assert policy_in([]) is None
    assert vx_range(None)[0] is None and "give --policy" in vx_range(None)[1]
    missing, why = vx_range("/nonexistent")
    assert missing is None and "/nonexistent" in why


@pytest.mark.skipif(not (POLICIES_DIR / "go1_fault_aware").is_dir(), reason="needs the shipped bundle")
def test_the_shipped_bundles_vx_range():
    assert vx_range("go1_fault_aware") == ((-1.0, 1.5), "bundle go1_fault_aware")


def test_diagnosis_distance_and_no_falls():
    summary = summarize(_trial())
    fault = summary["faults"][0]
    # After the onset: 100 estimates, 15 'normal' (2.0-2.28 s), 1 wrong (FR_hip), 84 FL_calf.
    assert fault["diagnosis"] == "FL_calf" and fault["diagnosis_correct"]
    assert fault["diagnosis_fraction"] == pytest.approx(0.84)
    assert fault["detection_latency_s"] == pytest.approx(0.3)
    assert summary["distance_m"] == pytest.approx(0.5 * 2.0 + 0.3 * 2.0 - 0.3 * 0.01, abs=1e-6)
    assert summary["falls"] == 0 and summary["first_fall_s"] is None


def test_a_fall_counts_once_and_lying_at_the_start_does_not():
    z = np.full(400, 0.28)
    z[:50] = 0.08  # lying before the stand-up
    z[300:] = 0.10  # falls at 3 s
    summary = summarize(_trial(z=z))
    assert summary["falls"] == 1 and summary["first_fall_s"] == pytest.approx(3.0)
    assert summary["started_down"] and summary["first_up_s"] == pytest.approx(0.5)


def test_a_trunk_rolled_past_fall_tilt_is_a_fall_at_full_height():
    data = _trial()
    half = np.deg2rad(70.0) / 2
    assert np.deg2rad(70.0) > spec.FALL_TILT
    data.quat_wxyz[300:] = [np.cos(half), np.sin(half), 0.0, 0.0]  # rolled 70 deg from 3 s, trunk still at 0.28 m
    summary = summarize(data)
    assert summary["falls"] == 1 and summary["first_fall_s"] == pytest.approx(3.0)


def test_no_command_no_faults():
    data = _trial()
    data.cmd_t, data.cmd_vx, data.faults = np.zeros(0), np.zeros(0), []
    summary = summarize(data)
    assert summary["rmse_vx"] is None and summary["faults"] == []


def _fault_state(mode, onset_s):
    sec = int(onset_s)
    onset = [SimpleNamespace(sec=sec if m else 0, nanosec=int(round((onset_s - sec) * 1e9)) if m else 0) for m in mode]
    return SimpleNamespace(mode=mode, onset=onset)


def test_fault_events_from_fault_state_messages():
    normal = [0] * 12
    calf = list(normal)
    calf[FL_CALF] = 1
    t0 = 100_000_000_000  # bag start, ns
    msgs = [
        (0.0, _fault_state(normal, 0.0)),
        (2.0, _fault_state(calf, 102.0)),
        (2.5, _fault_state(calf, 102.0)),  # periodic repeat: same fault
        (3.0, _fault_state(normal, 0.0)),  # cleared
    ]
    events = _fault_events(msgs, t0)
    assert events == [FaultEvent("FL_calf", "zero_torque", onset=pytest.approx(2.0), end=3.0)]


def test_plot_and_text(tmp_path):
    data = _trial()
    summary = summarize(data)
    summary.update(bag="x", plot=str(plot(data, summary, tmp_path / "r.png")))
    assert (tmp_path / "r.png").stat().st_size > 10_000
    text = format_summary(summary)
    assert "FL_calf zero_torque at 2.00 s" in text and "estimator says FL_calf" in text
