"""impaired_loco.attitude: tilt and roll-pitch-yaw against rotations built by hand."""

import math

import numpy as np
import pytest

from impaired_loco.attitude import quat_to_rpy, tilt


def axis_quat(axis: int, angle: float) -> np.ndarray:
    q = np.zeros(4)
    q[0], q[1 + axis] = math.cos(angle / 2.0), math.sin(angle / 2.0)
    return q


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def test_tilt_is_the_angle_of_a_roll_or_pitch_and_ignores_yaw():
    for axis in (0, 1):
        assert float(tilt(axis_quat(axis, math.radians(70.0)))) == pytest.approx(math.radians(70.0))
    assert float(tilt(axis_quat(2, 2.0))) == pytest.approx(0.0, abs=1e-12)
    upside_down = axis_quat(0, math.pi)
    assert float(tilt(upside_down)) == pytest.approx(math.pi)


def test_tilt_batches_normalizes_and_says_nan_for_no_quaternion():
    q = quat_mul(axis_quat(2, 1.0), axis_quat(1, 0.4))  # yaw then pitch: tilted 0.4 rad
    batch = np.stack([q, 3.0 * q, axis_quat(0, 0.0)])
    np.testing.assert_allclose(tilt(batch), [0.4, 0.4, 0.0], atol=1e-12)
    assert np.isnan(tilt(np.zeros(4))) and np.isnan(tilt(np.array([np.nan, 0.0, 0.0, 0.0])))


@pytest.mark.parametrize("rpy", [(0.3, 0.0, 0.0), (0.0, -0.7, 0.0), (0.0, 0.0, 2.5), (0.2, -0.4, 1.9),
                                 (-1.2, 1.1, -3.0)])
def test_quat_to_rpy_inverts_rz_ry_rx(rpy):
    roll, pitch, yaw = rpy
    q = quat_mul(quat_mul(axis_quat(2, yaw), axis_quat(1, pitch)), axis_quat(0, roll))
    np.testing.assert_allclose(quat_to_rpy(q), rpy, atol=1e-12)
    np.testing.assert_allclose(quat_to_rpy(-2.0 * q), rpy, atol=1e-12)  # the same rotation, not unit
