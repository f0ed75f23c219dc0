"""What crosses the bridge's layers every cycle: joint targets going out, robot state coming in. No ROS.

Arrays are (12,) in robot order (impaired_loco.robot_spec: the SDK motor order), in joint units (rad, rad/s,
N m). Transports convert to their wire format; everything above them sees only these two types. The targets
type is the stack's one JointTargets (impaired_loco.command), re-exported here for the bridge's tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from impaired_loco.attitude import tilt
from impaired_loco.command import JointTargets
from impaired_loco.plausibility import Finding, StateGate

__all__ = ["JointTargets", "RobotState"]


@dataclass(frozen=True)
class RobotState:
    """One measurement of the robot. Sensors a transport does not have are None (a CAN bus has no IMU)."""

    stamp: float  # s, time.monotonic() when received (CAN: the oldest of the 12 motor replies in it)
    q: np.ndarray  # rad
    dq: np.ndarray  # rad/s
    tau_est: np.ndarray  # N m, the motors' torque estimate
    temperature: np.ndarray | None = None  # deg C per motor
    quaternion: np.ndarray | None = None  # (4,) w, x, y, z: trunk attitude
    gyro: np.ndarray | None = None  # (3,) rad/s, IMU frame
    acc: np.ndarray | None = None  # (3,) m/s^2, IMU frame, includes gravity
    foot_force: np.ndarray | None = None  # (4,) N, leg order
    tick: int | None = None  # the robot's own counter (Go1 LowState.tick)
    motor_error: np.ndarray | None = None  # per motor, 0 = fine, else its error (Go1: the mode byte; CAN: the code)

    def implausible(self, gate: StateGate) -> Finding | None:
        """What `gate` (impaired_loco.plausibility, the one checker of every transport) finds wrong, or None."""
        return gate.check(self.stamp, self.q, self.dq, quaternion=self.quaternion, foot_force=self.foot_force,
                          temperature=self.temperature, motor_error=self.motor_error, tau_est=self.tau_est,
                          gyro=self.gyro, acc=self.acc)

    def tilt(self) -> float | None:
        """Angle between the trunk's z axis and the vertical (rad, impaired_loco.attitude); None without an IMU."""
        if self.quaternion is None:
            return None
        angle = float(tilt(self.quaternion))
        return angle if math.isfinite(angle) else None
