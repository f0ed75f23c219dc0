"""The low-level joint command: what the policy node sends and both bridges run. No ROS.

One `JointTargets` is the content of one impaired_loco_interfaces/JointCommand: five (12,) float64 arrays in
robot order (impaired_loco.robot_spec, the SDK motor order), in joint units (rad, rad/s, N m/rad, N m s/rad,
N m). The Go1 motor board runs, per joint, at its own kHz rate (`motor_torque`, here once for the whole stack;
impaired_loco.model.pd_torque clamps it for the simulator and the emulator):

    torque = kp (q - q_meas) + kd (dq - dq_meas) + tau, clamped to the motor's torque limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impaired_loco import robot_spec as spec

FIELDS: tuple[str, ...] = ("q", "dq", "kp", "kd", "tau")  # JointCommand's arrays, in its order


@dataclass(frozen=True)
class JointTargets:
    """One low-level command, (12,) arrays in robot order; see the module docstring for the law they feed.

    Not validated at construction (a transport must be able to hold, and report, a bad command): call `problem`.
    """

    q: np.ndarray  # rad, position target
    dq: np.ndarray  # rad/s, velocity target
    kp: np.ndarray  # N m/rad, >= 0
    kd: np.ndarray  # N m s/rad, >= 0
    tau: np.ndarray  # N m, feed-forward

    @classmethod
    def from_arrays(cls, q, dq, kp, kd, tau) -> JointTargets:
        """Copies of array-likes (a ROS message's sequences) as float64 arrays; not validated (see `problem`)."""
        return cls(*(np.array(v, dtype=np.float64) for v in (q, dq, kp, kd, tau)))

    @classmethod
    def hold(cls, q, kp: float | np.ndarray, kd: float | np.ndarray) -> JointTargets:
        """Track the pose `q` with gains `kp`, `kd` (scalars or (12,)); no velocity target, no feed-forward."""
        n = spec.NUM_JOINTS
        return cls(
            q=np.array(q, dtype=np.float64), dq=np.zeros(n),
            kp=np.broadcast_to(np.asarray(kp, dtype=np.float64), (n,)).copy(),
            kd=np.broadcast_to(np.asarray(kd, dtype=np.float64), (n,)).copy(), tau=np.zeros(n),
        )

    @classmethod
    def damping(cls, q_hold=None) -> JointTargets:
        """Damping: kp 0, kd DAMPING_KD, tau 0; the robot sinks slowly. `q_hold` (default zeros) only fills the
        position field, unused with kp = 0, so that logs show where the joints were."""
        return cls.hold(np.zeros(spec.NUM_JOINTS) if q_hold is None else q_hold, 0.0, spec.DAMPING_KD)

    @classmethod
    def passive(cls, q_hold=None) -> JointTargets:
        """No torque at all: kp = kd = tau = 0. `q_hold` (default zeros) as in `damping`."""
        return cls.hold(np.zeros(spec.NUM_JOINTS) if q_hold is None else q_hold, 0.0, 0.0)

    def torque(self, q_meas: np.ndarray, dq_meas: np.ndarray) -> np.ndarray:
        """What the motor board's law computes from the measured q, dq, before the motor's own saturation."""
        return motor_torque(self.q, self.dq, self.kp, self.kd, self.tau, q_meas, dq_meas)

    def problem(self) -> str | None:
        """None when the command can be used, else why not: the first field (in FIELDS order) that has the
        wrong shape or a NaN/inf, then the first negative gain, naming the joint."""
        for name in FIELDS:
            value = getattr(self, name)
            if value.shape != (spec.NUM_JOINTS,):
                return f"{name} has {value.size} entries (shape {value.shape}), expected ({spec.NUM_JOINTS},)"
            finite = np.isfinite(value)
            if not finite.all():
                bad = int(np.flatnonzero(~finite)[0])
                return f"{name}[{spec.JOINT_SHORT_NAMES[bad]}] is {value[bad]} (NaN or inf)"
        for name in ("kp", "kd"):
            value = getattr(self, name)
            if np.any(value < 0.0):
                bad = int(np.flatnonzero(value < 0.0)[0])
                return f"{name}[{spec.JOINT_SHORT_NAMES[bad]}] is negative ({value[bad]}); gains must be >= 0"
        return None


def motor_torque(q: np.ndarray, dq: np.ndarray, kp: np.ndarray, kd: np.ndarray, tau: np.ndarray,
                 q_meas: np.ndarray, dq_meas: np.ndarray) -> np.ndarray:
    """The motor board's law of the module docstring, before the motor's own saturation (arrays broadcast)."""
    return kp * (q - q_meas) + kd * (dq - dq_meas) + tau
