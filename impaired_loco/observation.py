"""The one observation builder, shared by training and the policy node so they cannot drift apart.

It builds o_t only from what the robot's controller has: joint positions and velocities, the IMU (gyro and
orientation), foot forces, the velocity command, the policy's own last two actions as it sent them, and the
gait clock it keeps itself. Nothing privileged (true fault, friction, base velocity) ever enters it.

Order inside one control step, identical on the robot and in training:
  1. `observe(...)` builds o_t from the state at t and pushes it onto the 30-step history;
  2. the estimator reads `history` (o_{t-29} .. o_t) and the policy acts on (o_t, z_hat_t);
  3. `record_action(a_t)` remembers the action as sent and advances the gait clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from impaired_loco import gait
from impaired_loco import robot_spec as spec

# (name, size, scale); the observation is the concatenation in this order.
TERMS: tuple[tuple[str, int, float], ...] = (
    ("joint_pos", spec.NUM_JOINTS, 1.0),  # q - q_default, rad
    ("joint_vel", spec.NUM_JOINTS, 0.05),  # dq, rad/s
    ("ang_vel", 3, 0.25),  # gyro, rad/s, IMU frame
    ("gravity", 3, 1.0),  # unit gravity in the trunk frame, from the IMU orientation
    ("foot_contact", spec.NUM_LEGS, 1.0),  # 1 when foot force > FOOT_CONTACT_FORCE
    ("command", 3, 1.0),  # vx, vy (m/s), yaw rate (rad/s), scaled per component below
    ("gait_clock", spec.NUM_LEGS, 1.0),  # sin(2 pi phi_foot)
    ("last_action", spec.NUM_JOINTS, 1.0),  # a_{t-1} as sent
    ("prev_action", spec.NUM_JOINTS, 1.0),  # a_{t-2} as sent
)
COMMAND_SCALE: np.ndarray = np.array([2.0, 2.0, 0.25])  # replaces the 1.0 of "command" above
OBS_DIM: int = sum(size for _, size, _ in TERMS)
HISTORY_LENGTH: int = 30
OBS_CLIP: float = 100.0
ACTION_CLIP: float = 4.0


def _scale_vector() -> np.ndarray:
    scales = [np.full(size, scale) for name, size, scale in TERMS if name != "command"]
    names = [name for name, _, _ in TERMS]
    scales.insert(names.index("command"), COMMAND_SCALE)
    return np.concatenate(scales)


OBS_SCALE: np.ndarray = _scale_vector()


def layout() -> list[dict]:
    """Slices, sizes and scales of every term, as written into a policy bundle's metadata."""
    out, start = [], 0
    for name, size, scale in TERMS:
        entry = {"name": name, "start": start, "size": size, "scale": scale}
        if name == "command":
            entry["scale"] = COMMAND_SCALE.tolist()
        out.append(entry)
        start += size
    return out


def projected_gravity(quat_wxyz: np.ndarray) -> np.ndarray:
    """Unit gravity vector in the trunk frame from the trunk orientation (w, x, y, z), shape (N, 4) -> (N, 3)."""
    w, x, y, z = (quat_wxyz[:, i] for i in range(4))
    return -np.stack([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)], axis=1)


def action_to_target(action: np.ndarray) -> np.ndarray:
    """Joint position targets for an action: default pose + scale * a, clamped to the safe limits."""
    target = spec.DEFAULT_JOINT_POS + spec.ACTION_SCALE * np.clip(action, -ACTION_CLIP, ACTION_CLIP)
    return np.clip(target, spec.SAFE_POSITION_LOWER, spec.SAFE_POSITION_UPPER)


@dataclass
class ObservationPipeline:
    """Observation state for a batch of robots (one on the robot, thousands in training)."""

    num_envs: int
    history_length: int = HISTORY_LENGTH
    gait_frequency: float = gait.GAIT_FREQUENCY
    control_dt: float = spec.CONTROL_DT
    last_action: np.ndarray = field(init=False)
    prev_action: np.ndarray = field(init=False)
    phase: np.ndarray = field(init=False)
    history: np.ndarray = field(init=False)  # (N, H, OBS_DIM), oldest first
    _fresh: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        n = self.num_envs
        self.last_action = np.zeros((n, spec.NUM_JOINTS))
        self.prev_action = np.zeros((n, spec.NUM_JOINTS))
        self.phase = np.zeros(n)
        self.history = np.zeros((n, self.history_length, OBS_DIM), dtype=np.float32)
        self._fresh = np.ones(n, dtype=bool)

    def reset(self, env_ids: np.ndarray | None = None) -> None:
        """Forget actions, clock and history (all robots, or those in `env_ids`)."""
        ids = slice(None) if env_ids is None else env_ids
        self.last_action[ids] = 0.0
        self.prev_action[ids] = 0.0
        self.phase[ids] = 0.0
        self.history[ids] = 0.0
        self._fresh[ids] = True

    def observe(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        gyro: np.ndarray,
        quat_wxyz: np.ndarray,
        foot_force: np.ndarray,
        command: np.ndarray,
    ) -> np.ndarray:
        """Build o_t, shape (N, OBS_DIM), and push it onto the history.

        Args:
            q, dq: joint positions (rad) and velocities (rad/s), (N, 12), robot order.
            gyro: trunk angular velocity (rad/s), (N, 3). quat_wxyz: trunk orientation, (N, 4).
            foot_force: foot normal force (N), (N, 4), leg order. command: (vx, vy, yaw rate), (N, 3).
        """
        contact = (foot_force > spec.FOOT_CONTACT_FORCE).astype(np.float64)
        raw = np.concatenate(
            [
                q - spec.DEFAULT_JOINT_POS,
                dq,
                gyro,
                projected_gravity(quat_wxyz),
                contact,
                command,
                gait.clock_inputs(self.phase),
                self.last_action,
                self.prev_action,
            ],
            axis=1,
        )
        obs = np.clip(raw * OBS_SCALE, -OBS_CLIP, OBS_CLIP).astype(np.float32)
        self.history[:, :-1] = self.history[:, 1:]
        self.history[:, -1] = obs
        if self._fresh.any():
            # A fresh history starts as copies of the first observation, not as zeros the robot never saw.
            self.history[self._fresh] = obs[self._fresh, None, :]
            self._fresh[:] = False
        return obs

    def record_action(self, action: np.ndarray) -> None:
        """Remember a_t as sent (clipped) and advance the gait clock by one control step."""
        self.prev_action = self.last_action.copy()
        self.last_action = np.clip(action, -ACTION_CLIP, ACTION_CLIP).astype(np.float64)
        self.phase = np.mod(self.phase + self.gait_frequency * self.control_dt, 1.0)
