"""The trunk's attitude from its orientation quaternion (w, x, y, z): tilt from the vertical, roll-pitch-yaw. No ROS.

The one copy of these formulas in the stack: the hardware bridge's tilt trip, the controller's fall check, the
trial report's falls, the emulator's LowState.rpy and the URDF's origins call them. A quaternion need not be of
unit norm (an IMU's reading is only close to it): each formula normalizes.
"""

from __future__ import annotations

import math

import numpy as np


def tilt(quat_wxyz: np.ndarray) -> np.ndarray:
    """Angle (rad) between the trunk's z axis and the world's vertical, of (4,) or (N, 4) quaternions.

    The trunk's z axis has world z component 1 - 2 (x^2 + y^2) / |q|^2; the tilt is its arc cosine. Returns a
    0-d array for one quaternion, (N,) for N; NaN where a quaternion is zero or holds a NaN.
    """
    q = np.asarray(quat_wxyz, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xy = x * x + y * y
    with np.errstate(invalid="ignore", divide="ignore"):  # zero or inf norm: NaN, said in the docstring
        cos = 1.0 - 2.0 * xy / (w * w + z * z + xy)
    return np.arccos(np.minimum(1.0, np.maximum(-1.0, cos)))


def quat_to_rpy(quat_wxyz: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) in rad about fixed axes, R = Rz(yaw) Ry(pitch) Rx(roll): URDF's rpy, LowState.rpy."""
    # One quaternion at a time (the emulator's 500 Hz LowState): math on floats is 4x faster than numpy here.
    w, x, y, z = (float(v) for v in quat_wxyz)
    n2 = w * w + x * x + y * y + z * z
    return np.array([
        math.atan2(2.0 * (w * x + y * z), n2 - 2.0 * (x * x + y * y)),
        math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x) / n2))),
        math.atan2(2.0 * (w * z + x * y), n2 - 2.0 * (y * y + z * z)),
    ])
