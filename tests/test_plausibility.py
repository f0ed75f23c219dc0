"""impaired_loco.plausibility: which reported states a bridge refuses, and which of them damp at once."""

from __future__ import annotations

import numpy as np
import pytest

from impaired_loco import robot_spec as spec
from impaired_loco.plausibility import PlausibilityConfig, StateGate

N = spec.NUM_JOINTS
FL_CALF = spec.resolve_joint("FL_calf").index


def check(gate, t=0.0, q=None, dq=None, **kw):
    q = spec.DEFAULT_JOINT_POS.copy() if q is None else q
    return gate.check(t, q, np.zeros(N) if dq is None else dq, **kw)


def with_value(base, index, value):
    out = base.copy()
    out[index] = value
    return out


@pytest.mark.parametrize("q_value, cause", [(1.5, "position_range"), (1e30, "position_range"),
                                            (np.nan, "non_finite"), (-np.inf, "non_finite")])
def test_impossible_joint_positions_damp_at_once(q_value, cause):
    finding = check(StateGate(), q=with_value(spec.DEFAULT_JOINT_POS, FL_CALF, q_value))
    assert finding.cause == cause and finding.damp and "FL_calf" in finding.message


def test_velocity_and_jump():
    gate = StateGate()
    assert check(gate, dq=with_value(np.zeros(N), 0, 100.0)).cause == "velocity_limit"
    assert check(gate, t=0.0) is None
    jumped = with_value(spec.DEFAULT_JOINT_POS, 1, spec.DEFAULT_JOINT_POS[1] + 2.0)
    finding = check(gate, t=0.002, q=jumped)  # 2 rad in 2 ms (+ 50 ms allowance for late reads): > 30 rad/s
    assert finding.cause == "position_jump" and finding.damp
    late = with_value(spec.DEFAULT_JOINT_POS, 2, spec.DEFAULT_JOINT_POS[2] - 0.153)
    assert check(StateGate(), t=0.0) is None
    gate2 = StateGate()
    check(gate2, t=0.0)
    assert check(gate2, t=0.003, q=late) is None  # 0.153 rad read 3 ms apart: a burst read late, not a jump
    assert check(gate, t=0.5, q=jumped) is None  # over 0.5 s the velocity limit explains it
    gate.forget()
    assert check(gate, t=0.502, q=spec.DEFAULT_JOINT_POS) is None  # no reference after a loss


def test_motor_error_and_temperature():
    gate = StateGate()
    finding = check(gate, motor_error=with_value(np.zeros(N, dtype=int), FL_CALF, 0x08))
    assert finding.cause == "motor_error" and "0x08" in finding.message and finding.damp
    for hot in (120.0, 200.0):
        assert check(gate, temperature=with_value(np.full(N, 40.0), 2, hot)).cause == "temperature"
    assert check(gate, temperature=np.full(N, np.nan)) is None  # a transport without sensors


def test_imu_and_foot_force_damp_after_a_run():
    gate = StateGate(PlausibilityConfig(soft_limit=3))
    big = np.array([1000.0, 0.0, 0.0, 0.0])
    first = check(gate, quaternion=big)
    assert first.cause == "quaternion_norm" and not first.damp
    assert check(gate) is None  # a good one resets the run
    findings = [check(gate, foot_force=np.array([32767.0, 0, 0, 0])) for _ in range(3)]
    assert [f.damp for f in findings] == [False, False, True] and findings[0].cause == "foot_force"


def test_config_validation():
    assert PlausibilityConfig().problems() == []
    with pytest.raises(ValueError, match="soft_limit"):
        StateGate(PlausibilityConfig(soft_limit=0))


@pytest.mark.parametrize("field, value, cause", [
    ("gyro", np.array([0.0, np.inf, 0.0]), "gyroscope"), ("gyro", np.array([-40.0, 0.0, 0.0]), "gyroscope"),
    ("acc", np.array([0.0, 0.0, np.nan]), "accelerometer"), ("acc", np.array([300.0, 0.0, 9.8]), "accelerometer"),
])
def test_a_non_finite_or_impossible_imu_is_refused_and_damps_after_a_run(field, value, cause):
    gate = StateGate(PlausibilityConfig(soft_limit=3))
    assert check(gate, gyro=np.array([0.5, -2.0, 30.0]), acc=np.array([0.0, 50.0, 9.8])) is None  # a landing
    findings = [check(gate, **{field: value}) for _ in range(4)]
    assert [f.cause for f in findings] == [cause] * 4 and [f.damp for f in findings] == [False, False, True, True]
    assert findings[2].message == findings[3].message  # one line for a run however long
    assert check(gate, gyro=np.zeros(3), acc=np.array([0.0, 0.0, 9.81])) is None
    assert not check(gate, **{field: value}).damp  # a good state ended the run
    assert PlausibilityConfig(gyro_max=0.0).problems() and PlausibilityConfig(acc_max=np.nan).problems()

