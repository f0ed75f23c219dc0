"""impaired_loco.command.JointTargets: constructors, validation and the motor law, against hand-written values."""

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from impaired_loco import robot_spec as spec
from impaired_loco import model
from impaired_loco.command import FIELDS, JointTargets

N = 12
FL_CALF = 5  # robot order FR, FL, RR, RL with hip, thigh, calf each: 1 * 3 + 2
RR_HIP = 6
JOINT_COMMAND_MSG = (
    Path(__file__).resolve().parents[1] / "ros2_ws/src/impaired_loco_interfaces/msg/JointCommand.msg"
)


def zeros(**change) -> JointTargets:
    return dataclasses.replace(JointTargets(*(np.zeros(N) for _ in range(5))), **change)


def test_fields_are_joint_command_arrays_in_order():
    arrays = re.findall(r"^float64\[12\] (\w+)$", JOINT_COMMAND_MSG.read_text(), flags=re.M)
    assert arrays == ["q", "dq", "kp", "kd", "tau"]
    assert FIELDS == tuple(arrays) == tuple(f.name for f in dataclasses.fields(JointTargets))


def test_damping_is_kd_5_and_nothing_else():
    d = JointTargets.damping()
    assert spec.DAMPING_KD == 5.0
    for name in ("q", "dq", "kp", "tau"):
        np.testing.assert_array_equal(getattr(d, name), np.zeros(N))
    np.testing.assert_array_equal(d.kd, np.full(N, 5.0))
    assert d.problem() is None


def test_damping_and_passive_copy_the_hold_pose():
    pose = [0.1 * i for i in range(N)]  # a list, as a ROS message's sequence
    d, p = JointTargets.damping(pose), JointTargets.passive(pose)
    for t in (d, p):
        assert t.q.dtype == np.float64 and t.q[FL_CALF] == pytest.approx(0.5)
    np.testing.assert_array_equal(p.kp, np.zeros(N))
    np.testing.assert_array_equal(p.kd, np.zeros(N))
    np.testing.assert_array_equal(p.tau, np.zeros(N))
    src = np.ones(N)
    held = JointTargets.damping(src)
    src[0] = 7.0
    assert held.q[0] == 1.0  # a copy, not a view of the caller's array


def test_fields_are_separate_arrays():
    d = JointTargets.damping()
    d.q[0] = 1.0  # e.g. a fault written into q must not leak into dq, kp or tau
    assert d.dq[0] == 0.0 and d.kp[0] == 0.0 and d.tau[0] == 0.0


def test_hold_broadcasts_scalar_gains_and_keeps_per_joint_gains():
    t = JointTargets.hold(spec.DEFAULT_JOINT_POS, 60.0, 3.0)
    np.testing.assert_array_equal(t.kp, np.full(N, 60.0))
    np.testing.assert_array_equal(t.kd, np.full(N, 3.0))
    np.testing.assert_array_equal(t.dq, np.zeros(N))
    np.testing.assert_array_equal(t.tau, np.zeros(N))
    kp = np.arange(N, dtype=float)
    np.testing.assert_array_equal(JointTargets.hold(np.zeros(N), kp, 1.0).kp, kp)


def test_from_arrays_makes_float64_copies():
    q = np.arange(N, dtype=np.float32)
    t = JointTargets.from_arrays(q, [0] * N, [20] * N, [0.5] * N, (1,) * N)
    q[0] = 9.0
    assert t.q[0] == 0.0 and t.q[3] == 3.0
    assert all(getattr(t, name).dtype == np.float64 for name in FIELDS)
    assert t.kp[0] == 20.0 and t.kd[0] == 0.5 and t.tau[0] == 1.0
    assert t.problem() is None


def test_wrong_shape_is_named():
    assert zeros(dq=np.zeros(4)).problem() == "dq has 4 entries (shape (4,)), expected (12,)"
    assert zeros(q=np.zeros((12, 1))).problem() == "q has 12 entries (shape (12, 1)), expected (12,)"


@pytest.mark.parametrize("bad, shown", [(np.nan, "nan"), (np.inf, "inf"), (-np.inf, "-inf")])
def test_non_finite_value_names_field_and_joint(bad, shown):
    q = np.zeros(N)
    q[FL_CALF] = bad
    assert zeros(q=q).problem() == f"q[FL_calf] is {shown} (NaN or inf)"


def test_negative_gain_names_field_and_joint():
    kd = np.ones(N)
    kd[RR_HIP] = -1.0
    assert zeros(kd=kd).problem() == "kd[RR_hip] is negative (-1.0); gains must be >= 0"


def test_first_problem_in_field_order():
    # tau is NaN and kp negative: kp comes before tau, but non-finite values are checked before signs.
    kp, tau = np.full(N, -1.0), np.full(N, np.nan)
    assert zeros(kp=kp, tau=tau).problem() == "tau[FR_hip] is nan (NaN or inf)"
    assert zeros(kp=kp).problem() == "kp[FR_hip] is negative (-1.0); gains must be >= 0"


def test_negative_feed_forward_and_targets_are_fine():
    assert zeros(q=np.full(N, -1.0), dq=np.full(N, -2.0), tau=np.full(N, -3.0)).problem() is None


def test_torque_is_the_board_law_and_pd_torque_clamps_it():
    t = JointTargets(q=np.full(N, 0.5), dq=np.full(N, 1.0), kp=np.full(N, 20.0), kd=np.full(N, 2.0),
                     tau=np.full(N, -1.0))
    q, dq = np.full(N, 0.4), np.full(N, -0.5)
    np.testing.assert_allclose(t.torque(q, dq), 20.0 * 0.1 + 2.0 * 1.5 - 1.0)  # 4 N m on every joint
    limit = np.full(N, 3.0)
    np.testing.assert_allclose(model.pd_torque(t.q, t.dq, t.kp, t.kd, t.tau, q, dq, limit), 3.0)
