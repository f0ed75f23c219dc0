"""Reward terms as small named functions, and the one weights table.

Total reward per step = clip(sum_k weight_k * term_k * dt, min=0) + termination (a one-off penalty,
not scaled by dt, added after the clip), as in legged_gym / the CPU recipe of training_anchors section 8.
The three gait terms of the paper's Table "selectively utilized reward terms" (swing phase tracking,
stance phase tracking, foot swing tracking) count only while the robot's joints are all normal; the fault terms
(not in the paper) only while a joint is impaired.

Tracking has a broad and a fine term per command part: the broad one pulls from far off, the fine one pays for
the last tenths. With the broad terms alone in normal walking (and 0.5 weight on yaw), the shipped bundles
reached 0.27 rad/s of a 0.5 rad/s turn and 0.18 m/s of a 0.3 m/s sideways command: 0.23 rad/s short cost 19 %
of a term worth a third of the linear one. The broad yaw term's sigma grows with the commanded rate, so that a
3 rad/s turn in place still pays something at 1.5 rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TRACKING_SIGMA: float = 0.25  # (m/s)^2 and (rad/s)^2; the yaw term's grows with max(1, |rate|)^2
FINE_TRACKING_SIGMA: float = 0.05  # (m/s)^2 and (rad/s)^2: 0.2 off the command keeps 45 % of the term, not 85 %
SWING_FORCE_SCALE: float = 30.0  # N: a swing foot pushing this hard scores exp(-1)
STANCE_SLIP_SIGMA: float = 0.25  # (m/s)^2, the paper's exp(-|v_xy|^2 / 0.25)
SWING_HEIGHT: float = 0.08  # m of foot clearance commanded at mid-swing
FOOT_RADIUS: float = 0.023  # m: foot site height when standing on the floor
AIR_TIME_TARGET: float = 0.2  # s, the swing duration of the 2.5 Hz trot clock
AIR_TIME_MAX: float = 0.3  # s: a longer swing earns no more than this one
MOVING_SPEED: float = 0.1  # m/s: a planar command slower than this is standing still...
MOVING_YAW_RATE: float = 0.2  # rad/s: ...unless it turns faster than this (in place)

WEIGHTS: dict[str, float] = {
    "tracking_lin_vel": 1.5,
    "tracking_ang_vel": 0.75,
    "fine_tracking_lin_vel": 1.5,
    "fine_tracking_ang_vel": 0.75,
    "lin_vel_z": -2.0,
    "ang_vel_xy": -0.05,
    "orientation": -1.0,
    "torques": -2e-5,
    "action_rate": -0.01,
    "feet_air_time": 1.0,
    "pose": -0.1,
    "swing_phase_tracking": 1.0,
    "stance_phase_tracking": 1.0,
    "foot_swing_tracking": -30.0,
    "fault_overshoot": -4.0,
}
GAIT_TERMS: frozenset[str] = frozenset({"swing_phase_tracking", "stance_phase_tracking", "foot_swing_tracking"})
FAULT_TERMS: frozenset[str] = frozenset({"fault_overshoot"})
TERMINATION_PENALTY: float = -1.0


@dataclass
class RewardInputs:
    """What the terms read, for N envs (robot order / leg order)."""

    command: np.ndarray  # (N, 3) vx, vy, yaw rate
    base_lin_vel: np.ndarray  # (N, 3) trunk frame
    base_ang_vel: np.ndarray  # (N, 3) trunk frame
    gravity: np.ndarray  # (N, 3) unit gravity in trunk frame
    torques: np.ndarray  # (N, 12), 0 on an impaired joint
    action: np.ndarray  # (N, 12)
    last_action: np.ndarray  # (N, 12)
    joint_pos_error: np.ndarray  # (N, 12) q - q_default, 0 on an impaired joint
    first_contact: np.ndarray  # (N, 4) bool, touchdown this step
    air_time: np.ndarray  # (N, 4) s, air time ending at touchdown
    foot_force: np.ndarray  # (N, 4) N
    foot_vel_xy: np.ndarray  # (N, 4) m/s, world frame horizontal speed
    foot_height: np.ndarray  # (N, 4) m
    desired_contact: np.ndarray  # (N, 4) in [0, 1]
    swing_progress: np.ndarray  # (N, 4) 0..1..0 over swing


def tracking_lin_vel(r: RewardInputs) -> np.ndarray:
    err = np.sum((r.command[:, :2] - r.base_lin_vel[:, :2]) ** 2, axis=1)
    return np.exp(-err / TRACKING_SIGMA)


def fine_tracking_lin_vel(r: RewardInputs) -> np.ndarray:
    """The sharp linear-velocity term (until issue 24 `fault_tracking_lin_vel`, under faults only). Under faults,
    with only the broad term, fine-tunes ran 1.2-1.35 m/s on the 1.0 m/s command under calf faults while their
    latent read the speed to 0.05 m/s: 0.2 m/s too fast cost 15 % of that term, this one 55 %. In normal walking
    it pays for the sideways command's last 0.1 m/s, which the broad term hardly did (6 %)."""
    err = np.sum((r.command[:, :2] - r.base_lin_vel[:, :2]) ** 2, axis=1)
    return np.exp(-err / FINE_TRACKING_SIGMA)


def _command_speed(r: RewardInputs) -> np.ndarray:
    return np.linalg.norm(r.command[:, :2], axis=1)


def _moving(r: RewardInputs) -> np.ndarray:
    """The command asks to step: walking, or turning in place."""
    return (_command_speed(r) > MOVING_SPEED) | (np.abs(r.command[:, 2]) > MOVING_YAW_RATE)


def fault_overshoot(r: RewardInputs) -> np.ndarray:
    """Speed beyond the command along its direction (m/s; 0 when standing still, which the tracking terms
    cover). The sharp term's pull vanishes near the command: under FR_thigh locked the teacher held 1.06-1.12 m/s
    on the 1.0 m/s command and the deployed actor 1.17-1.22 (go1_fault_aware_t6, iterations 900-1000), so
    overshoot alone is charged linearly; undershoot is not, so a slow command under a fault stays worth walking."""
    speed = _command_speed(r)
    along = np.sum(r.command[:, :2] * r.base_lin_vel[:, :2], axis=1) / np.maximum(speed, 1e-6)
    return np.where(speed > MOVING_SPEED, np.maximum(along - speed, 0.0), 0.0)


def tracking_ang_vel(r: RewardInputs) -> np.ndarray:
    """Broad yaw-rate term, its sigma scaled by the commanded rate (relative error beyond 1 rad/s)."""
    scale = np.maximum(1.0, np.abs(r.command[:, 2])) ** 2
    return np.exp(-((r.command[:, 2] - r.base_ang_vel[:, 2]) ** 2) / (TRACKING_SIGMA * scale))


def fine_tracking_ang_vel(r: RewardInputs) -> np.ndarray:
    return np.exp(-((r.command[:, 2] - r.base_ang_vel[:, 2]) ** 2) / FINE_TRACKING_SIGMA)


def lin_vel_z(r: RewardInputs) -> np.ndarray:
    return r.base_lin_vel[:, 2] ** 2


def ang_vel_xy(r: RewardInputs) -> np.ndarray:
    return np.sum(r.base_ang_vel[:, :2] ** 2, axis=1)


def orientation(r: RewardInputs) -> np.ndarray:
    return np.sum(r.gravity[:, :2] ** 2, axis=1)


def torques(r: RewardInputs) -> np.ndarray:
    return np.sum(r.torques**2, axis=1)


def action_rate(r: RewardInputs) -> np.ndarray:
    return np.sum((r.action - r.last_action) ** 2, axis=1)


def feet_air_time(r: RewardInputs) -> np.ndarray:
    """Swings about as long as the clock's, no gain beyond AIR_TIME_MAX: under a fault the gait terms are off,
    and an unbounded air-time reward paid for ever longer strides (fine-tunes ran 1.2-1.35 m/s on the 1.0 m/s
    command under calf faults, with the teacher's true latent too). Turning in place steps too."""
    moving = _moving(r)
    air = np.minimum(r.air_time, AIR_TIME_MAX) - AIR_TIME_TARGET
    return np.sum(air * r.first_contact, axis=1) * moving


def pose(r: RewardInputs) -> np.ndarray:
    return np.sum(r.joint_pos_error**2, axis=1)


def swing_phase_tracking(r: RewardInputs) -> np.ndarray:
    """Swing feet should carry no force: mean over feet of (1 - C) exp(-(f / f0)^2)."""
    return np.mean((1.0 - r.desired_contact) * np.exp(-((r.foot_force / SWING_FORCE_SCALE) ** 2)), axis=1)


def stance_phase_tracking(r: RewardInputs) -> np.ndarray:
    """Stance feet should not slip: mean over feet of C exp(-|v_xy|^2 / 0.25)."""
    return np.mean(r.desired_contact * np.exp(-(r.foot_vel_xy**2) / STANCE_SLIP_SIGMA), axis=1)


def foot_swing_tracking(r: RewardInputs) -> np.ndarray:
    """Swing feet should follow the commanded clearance profile (walk-these-ways' feet_clearance_cmd)."""
    target = FOOT_RADIUS + SWING_HEIGHT * r.swing_progress
    return np.sum((1.0 - r.desired_contact) * (r.foot_height - target) ** 2, axis=1)


TERMS = {name: globals()[name] for name in WEIGHTS}


def compute(r: RewardInputs, normal: np.ndarray, dt: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Total reward before termination, shape (N,), and each weighted term for logging.

    Args:
        normal: (N,) bool, True while the env's joints are all normal (gait terms count only then, fault
            terms only otherwise).
    """
    total = np.zeros(r.command.shape[0])
    parts = {}
    for name, weight in WEIGHTS.items():
        value = TERMS[name](r) * weight * dt
        if name in GAIT_TERMS:
            value = value * normal
        elif name in FAULT_TERMS:
            value = value * ~normal
        parts[name] = value
        total += value
    return np.maximum(total, 0.0), parts
