"""Fault table validation and the actuator-side fault semantics, against hand-computed values."""

import math

import numpy as np
import pytest

from impaired_loco import model as go1
from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode, FaultTable, apply_faults, describe_faults, validate_fault_arrays

FL_CALF = 5  # motor index of FL_calf: legs FR, FL, ... with hip, thigh, calf each -> 1 * 3 + 2
RR_HIP = 6


def test_mode_numbers_match_fault_state_constants():
    assert (FaultMode.NORMAL, FaultMode.ZERO_TORQUE, FaultMode.LOCKED) == (0, 1, 2)


def _same(a, b):
    for x, y in zip(a.__dict__.values(), b.__dict__.values()):
        np.testing.assert_array_equal(x, y)


def test_zero_torque_then_clear():
    table = FaultTable()
    ok, msg = table.apply("FL_calf", "zero_torque", 0.0, 0.0, now=3.0, q_meas=None)
    assert ok, msg
    snap = table.snapshot()
    assert snap.mode[FL_CALF] == FaultMode.ZERO_TORQUE
    assert np.count_nonzero(snap.mode) == 1
    assert math.isnan(snap.lock_position[FL_CALF])
    assert snap.onset[FL_CALF] == 3.0 and snap.duration[FL_CALF] == 0.0
    ok, msg = table.apply("fl_calf_joint", "CLEAR", 0.0, 0.0, now=4.0, q_meas=None)
    assert ok and "cleared FL_calf" in msg
    assert np.all(table.snapshot().mode == FaultMode.NORMAL)
    assert np.all(table.snapshot().onset == 0.0)


def test_locked_at_explicit_angle_and_at_measured_angle():
    table = FaultTable()
    ok, msg = table.apply("FL_calf", "locked", -1.5, 2.0, now=1.0, q_meas=None)
    assert ok, msg
    assert table.snapshot().lock_position[FL_CALF] == -1.5
    q = spec.DEFAULT_JOINT_POS.copy()
    q[RR_HIP] = 0.05
    ok, msg = table.apply("RR_hip", "locked", math.nan, 0.0, now=1.5, q_meas=q)
    assert ok, msg
    snap = table.snapshot()
    assert snap.lock_position[RR_HIP] == 0.05
    assert snap.mode[FL_CALF] == snap.mode[RR_HIP] == FaultMode.LOCKED
    assert "FL_calf locked at -1.500 rad" in table.describe()


def test_measured_angle_just_outside_the_range_is_held_at_the_limit():
    table = FaultTable()
    q = spec.DEFAULT_JOINT_POS.copy()
    q[FL_CALF] = spec.POSITION_UPPER[FL_CALF] + 0.01
    assert table.apply("FL_calf", "locked", math.nan, 0.0, 0.0, q)[0]
    assert table.snapshot().lock_position[FL_CALF] == spec.POSITION_UPPER[FL_CALF]


@pytest.mark.parametrize(
    "joint, mode, lock, duration, q_meas, expected",
    [
        ("FL_knee", "zero_torque", 0.0, 0.0, None, "valid joints: FR_hip, FR_thigh"),
        ("12", "zero_torque", 0.0, 0.0, None, "valid joints"),
        ("FL_calf", "broken", 0.0, 0.0, None, "valid modes: zero_torque, locked, clear"),
        ("all", "zero_torque", 0.0, 0.0, None, "only valid with mode 'clear'"),
        ("all", "locked", 0.0, 0.0, None, "valid joints"),
        # FL_calf range is -2.818 .. -0.888 rad: 0.0 (the srv default) is outside it.
        ("FL_calf", "locked", 0.0, 0.0, None, "outside FL_calf's range [-2.818, -0.888] rad"),
        ("FL_calf", "locked", -2.9, 0.0, None, "outside"),
        ("FL_calf", "locked", math.inf, 0.0, None, "outside"),
        ("FL_calf", "locked", math.nan, 0.0, None, "no joint state has been received"),
        ("FL_calf", "zero_torque", 0.0, -1.0, None, "duration must be finite and >= 0"),
        ("FL_calf", "zero_torque", 0.0, math.nan, None, "duration"),
        ("FL_calf", "zero_torque", 0.0, math.inf, None, "duration"),
    ],
)
def test_rejected_requests_change_nothing(joint, mode, lock, duration, q_meas, expected):
    table = FaultTable()
    assert table.apply("RR_hip", "zero_torque", 0.0, 5.0, now=1.0, q_meas=None)[0]
    before = table.snapshot()
    ok, msg = table.apply(joint, mode, lock, duration, now=2.0, q_meas=q_meas)
    assert not ok
    assert expected in msg
    _same(table.snapshot(), before)


def test_nan_lock_with_nan_measurement_is_rejected():
    table = FaultTable()
    q = np.full(spec.NUM_JOINTS, np.nan)
    ok, msg = table.apply("FL_calf", "locked", math.nan, 0.0, 0.0, q)
    assert not ok and "explicit lock_position" in msg


def test_clear_all():
    table = FaultTable()
    table.apply("FL_calf", "zero_torque", 0.0, 0.0, 0.0, None)
    table.apply("RR_hip", "locked", 0.2, 0.0, 0.0, None)
    ok, msg = table.apply("ALL", "clear", 0.0, 0.0, 1.0, None)
    assert ok and "FL_calf zero_torque" in msg
    assert np.all(table.snapshot().mode == FaultMode.NORMAL)
    assert np.all(np.isnan(table.snapshot().lock_position))
    assert table.describe() == "none"


def test_timed_faults_expire_and_untimed_stay():
    table = FaultTable()
    table.apply("FL_calf", "zero_torque", 0.0, 2.0, now=10.0, q_meas=None)
    table.apply("RR_hip", "zero_torque", 0.0, 0.0, now=10.0, q_meas=None)
    assert table.expire(11.999) == []
    assert table.expire(12.0) == ["FL_calf"]
    snap = table.snapshot()
    assert snap.mode[FL_CALF] == FaultMode.NORMAL and snap.mode[RR_HIP] == FaultMode.ZERO_TORQUE
    assert table.expire(1e9) == []


def test_reapplying_replaces_the_fault():
    table = FaultTable()
    table.apply("FL_calf", "locked", -1.0, 0.0, 1.0, None)
    table.apply("FL_calf", "zero_torque", 0.0, 3.0, 2.0, None)
    snap = table.snapshot()
    assert snap.mode[FL_CALF] == FaultMode.ZERO_TORQUE
    assert math.isnan(snap.lock_position[FL_CALF])
    assert (snap.onset[FL_CALF], snap.duration[FL_CALF]) == (2.0, 3.0)


def _command():
    n = spec.NUM_JOINTS
    return (np.full(n, 0.5), np.full(n, 1.0), np.full(n, 35.0), np.full(n, 0.5), np.full(n, 2.0))


def test_apply_faults_zero_torque_and_locked_by_hand():
    modes = np.zeros(spec.NUM_JOINTS, dtype=np.uint8)
    lock = np.full(spec.NUM_JOINTS, np.nan)
    modes[FL_CALF] = FaultMode.ZERO_TORQUE
    modes[RR_HIP] = FaultMode.LOCKED
    lock[RR_HIP] = 0.3
    q, dq, kp, kd, tau = _command()
    q2, dq2, kp2, kd2, tau2, limit = apply_faults(q, dq, kp, kd, tau, modes, lock)
    # Healthy joints pass through unchanged.
    healthy = [i for i in range(spec.NUM_JOINTS) if i not in (FL_CALF, RR_HIP)]
    for before, after in zip((q, dq, kp, kd, tau), (q2, dq2, kp2, kd2, tau2)):
        np.testing.assert_array_equal(after[healthy], before[healthy])
    np.testing.assert_array_equal(limit[healthy], spec.TORQUE_LIMIT[healthy])
    # Zero torque: no gains, no feed-forward; the limit is the motor's.
    assert (kp2[FL_CALF], kd2[FL_CALF], tau2[FL_CALF]) == (0.0, 0.0, 0.0)
    assert limit[FL_CALF] == spec.TORQUE_LIMIT[FL_CALF]
    # Locked: stiff hold at 0.3 rad.
    assert (q2[RR_HIP], dq2[RR_HIP], tau2[RR_HIP]) == (0.3, 0.0, 0.0)
    assert (kp2[RR_HIP], kd2[RR_HIP], limit[RR_HIP]) == (spec.LOCK_KP, spec.LOCK_KD, spec.LOCK_TORQUE_LIMIT)
    # Inputs untouched.
    np.testing.assert_array_equal(kp, np.full(spec.NUM_JOINTS, 35.0))


def test_apply_faults_through_pd_torque():
    modes = np.zeros(spec.NUM_JOINTS, dtype=np.uint8)
    lock = np.full(spec.NUM_JOINTS, np.nan)
    modes[FL_CALF] = FaultMode.ZERO_TORQUE
    modes[RR_HIP] = FaultMode.LOCKED
    lock[RR_HIP] = 0.3
    q_meas, dq_meas = np.zeros(spec.NUM_JOINTS), np.full(spec.NUM_JOINTS, 0.2)
    *cmd, limit = apply_faults(*_command(), modes, lock)
    tau = go1.pd_torque(*cmd, q_meas, dq_meas, limit)
    # Healthy hip: 35 (0.5 - 0) + 0.5 (1 - 0.2) + 2 = 19.9 N m.
    assert tau[0] == pytest.approx(19.9)
    assert tau[FL_CALF] == 0.0
    # Locked hip: 300 (0.3 - 0) + 2 (0 - 0.2) = 89.6 N m, above the 23.7 N m motor limit, inside the lock limit.
    assert tau[RR_HIP] == pytest.approx(89.6)
    # A lock far away saturates at the lock limit.
    lock[RR_HIP] = 0.8
    *cmd, limit = apply_faults(*_command(), modes, lock)
    assert go1.pd_torque(*cmd, q_meas - 0.1, dq_meas, limit)[RR_HIP] == spec.LOCK_TORQUE_LIMIT


def test_apply_faults_broadcasts_over_a_batch():
    modes = np.zeros((3, spec.NUM_JOINTS), dtype=np.uint8)
    lock = np.full((3, spec.NUM_JOINTS), np.nan)
    modes[1, FL_CALF] = FaultMode.ZERO_TORQUE
    modes[2, RR_HIP] = FaultMode.LOCKED
    lock[2, RR_HIP] = -0.2
    batch = [np.tile(x, (3, 1)) for x in _command()]
    q, _, kp, _, _, limit = apply_faults(*batch, modes, lock)
    assert kp.shape == (3, spec.NUM_JOINTS)
    assert kp[1, FL_CALF] == 0.0 and kp[0, FL_CALF] == 35.0 and kp[2, RR_HIP] == spec.LOCK_KP
    assert q[2, RR_HIP] == -0.2 and limit[2, RR_HIP] == spec.LOCK_TORQUE_LIMIT


def test_validate_fault_arrays():
    modes = np.zeros(spec.NUM_JOINTS, dtype=np.uint8)
    lock = np.full(spec.NUM_JOINTS, np.nan)
    assert validate_fault_arrays(modes, lock) is None
    modes[FL_CALF] = FaultMode.LOCKED
    assert "outside" in validate_fault_arrays(modes, lock)  # NaN lock angle on a locked joint
    lock[FL_CALF] = -1.0
    assert validate_fault_arrays(modes, lock) is None
    modes[0] = 7
    assert "unknown fault mode 7 on FR_hip" in validate_fault_arrays(modes, lock)
    assert "12 entries" in validate_fault_arrays(modes[:4], lock)
    assert describe_faults(np.zeros(12), lock) == "none"


def test_zero_torque_is_one_semantic_kp_kd_tau_zero():
    """impaired_loco.faults.remove_torque is what apply_faults (sim bridge, training's PD) and the hardware bridge's
    damping use: no stiffness, no damping, no feed-forward on the joint, whatever was commanded."""
    from impaired_loco.faults import remove_torque

    modes = np.zeros(spec.NUM_JOINTS, dtype=np.uint8)
    modes[FL_CALF] = FaultMode.ZERO_TORQUE
    kp, kd, tau = np.full(12, 60.0), np.full(12, spec.DAMPING_KD), np.full(12, 2.0)
    kp_z, kd_z, tau_z = remove_torque(kp, kd, tau, modes)
    assert kp_z[FL_CALF] == kd_z[FL_CALF] == tau_z[FL_CALF] == 0.0
    assert np.all(np.delete(kp_z, FL_CALF) == 60.0) and np.all(np.delete(kd_z, FL_CALF) == spec.DAMPING_KD)
    full = apply_faults(np.zeros(12), np.zeros(12), kp, kd, tau, modes, np.full(12, np.nan))
    np.testing.assert_array_equal(full[2:5], (kp_z, kd_z, tau_z))
