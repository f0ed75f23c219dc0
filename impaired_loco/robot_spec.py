"""The one robot spec of the Unitree Go1: joint order, limits, default pose, gains, names.

Every package and the training code read these numbers from here; no other file may hard-code them.

Joint order is the Go1 SDK motor order (motor index 0..11): legs FR, FL, RR, RL, each hip (abduction,
the paper's "hip roll"), thigh ("hip pitch"), calf ("knee pitch"). The MuJoCo model lists its joints and
actuators in the same order, which a test checks.

Sources: unitree_ros go1_description (URDF limits), unitree_legged_sdk go1 v3.8 `go1_const.h` (SDK
position limits), mujoco_menagerie unitree_go1 (inertials), mujoco_playground go1 (home pose, gains).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LEGS: tuple[str, ...] = ("FR", "FL", "RR", "RL")
JOINT_TYPES: tuple[str, ...] = ("hip", "thigh", "calf")

# Short names (FR_hip) are what people type; full names (FR_hip_joint) are the URDF/MJCF joint names
# and what /joint_states carries.
JOINT_SHORT_NAMES: tuple[str, ...] = tuple(f"{leg}_{jt}" for leg in LEGS for jt in JOINT_TYPES)
JOINT_NAMES: tuple[str, ...] = tuple(f"{name}_joint" for name in JOINT_SHORT_NAMES)
NUM_JOINTS: int = len(JOINT_NAMES)
NUM_LEGS: int = len(LEGS)

FOOT_NAMES: tuple[str, ...] = tuple(f"{leg}_foot" for leg in LEGS)
TRUNK_BODY: str = "trunk"
IMU_SITE: str = "imu"
FLOOR_GEOM: str = "floor"


def _per_type(hip: float, thigh: float, calf: float) -> np.ndarray:
    return np.tile(np.array([hip, thigh, calf], dtype=np.float64), NUM_LEGS)


# URDF joint position limits (rad); the MuJoCo model uses these.
POSITION_LOWER: np.ndarray = _per_type(-0.863, -0.686, -2.818)
POSITION_UPPER: np.ndarray = _per_type(0.863, 4.501, -0.888)
# The SDK's tighter limits (go1_const.h): hip +-1.047, thigh -0.663..2.966, calf -2.721..-0.837.
SDK_POSITION_LOWER: np.ndarray = _per_type(-1.047, -0.663, -2.721)
SDK_POSITION_UPPER: np.ndarray = _per_type(1.047, 2.966, -0.837)
# What the safety layer clamps targets to: inside both the URDF and the SDK limits.
SAFE_POSITION_LOWER: np.ndarray = np.maximum(POSITION_LOWER, SDK_POSITION_LOWER)
SAFE_POSITION_UPPER: np.ndarray = np.minimum(POSITION_UPPER, SDK_POSITION_UPPER)

# URDF velocity (rad/s) and torque (N m) limits.
VELOCITY_LIMIT: np.ndarray = _per_type(30.1, 30.1, 20.06)
TORQUE_LIMIT: np.ndarray = _per_type(23.7, 23.7, 35.55)

# Home pose: hips splayed 0.1 rad outwards (left +, right -), as MuJoCo Playground's Go1 home key.
DEFAULT_JOINT_POS: np.ndarray = np.array(
    [-0.1, 0.9, -1.8, 0.1, 0.9, -1.8, -0.1, 0.9, -1.8, 0.1, 0.9, -1.8], dtype=np.float64
)
# Pose the robot lies in on the ground (Unitree's "lie down" pose); stand-up ramps start near it.
LYING_JOINT_POS: np.ndarray = _per_type(0.0, 1.25, -2.7)
DEFAULT_TRUNK_HEIGHT: float = 0.278  # m, trunk origin above the floor at the home pose

# PD gains of the walking policy: Playground's kp 35 walks on CPU within minutes; legged_gym's kp 20
# stalled in the CPU experiment (training_anchors section 8).
POLICY_KP: float = 35.0  # N m / rad
POLICY_KD: float = 0.5  # N m s / rad
ACTION_SCALE: float = 0.25  # rad per unit action: q_target = default + scale * a
# Stand-up / hold gains (Unitree guide and rl_sar use Kp 60-80, Kd 3-5 to stand).
STAND_KP: float = 60.0
STAND_KD: float = 3.0
# Damping mode: kp = 0, kd = DAMPING_KD, tau = 0. The robot sinks slowly instead of dropping.
DAMPING_KD: float = 5.0
# A locked (jammed) joint is modelled as a stiff hold at the lock angle.
LOCK_KP: float = 300.0
LOCK_KD: float = 2.0  # kd dt / I stays below 1.3 on the lightest folded joint (explicit PD is stable below 2)
LOCK_TORQUE_LIMIT: float = 200.0  # N m: a jammed gearbox holds far more than the motor can push

# Timing: physics at 250 Hz, policy at 50 Hz, the hardware low-level loop at 500 Hz.
PHYSICS_DT: float = 0.004  # s
CONTROL_DECIMATION: int = 5
CONTROL_DT: float = PHYSICS_DT * CONTROL_DECIMATION  # 0.02 s = 50 Hz
LOWLEVEL_DT: float = 0.002  # s, 500 Hz

# Foot contact from the foot force reading: above this normal force a foot counts as in contact.
FOOT_CONTACT_FORCE: float = 5.0  # N

# Falls: trunk below this height or tilted beyond this angle.
FALL_HEIGHT: float = 0.15  # m
FALL_TILT: float = np.deg2rad(60.0)  # rad

TOTAL_MASS: float = 12.743  # kg, sum of the model's bodies


@dataclass(frozen=True)
class JointId:
    """A joint resolved from a user-facing name."""

    index: int
    name: str  # full name, e.g. FL_calf_joint
    short_name: str  # e.g. FL_calf


def resolve_joint(name: str) -> JointId:
    """Resolve `FL_calf`, `FL_calf_joint` (any case) or a motor index string to a joint.

    Raises:
        ValueError: with the valid names, when the name is not a Go1 joint.
    """
    key = name.strip()
    if key.isdigit() and int(key) < NUM_JOINTS:
        idx = int(key)
        return JointId(idx, JOINT_NAMES[idx], JOINT_SHORT_NAMES[idx])
    lowered = key.lower().removesuffix("_joint")
    for idx, short in enumerate(JOINT_SHORT_NAMES):
        if short.lower() == lowered:
            return JointId(idx, JOINT_NAMES[idx], short)
    raise ValueError(f"unknown joint '{name}'; valid joints: {', '.join(JOINT_SHORT_NAMES)}")


def joint_type_indices(joint_type: str) -> list[int]:
    """Motor indices of one joint type ('hip', 'thigh' or 'calf') over the four legs."""
    offset = JOINT_TYPES.index(joint_type)
    return [leg * len(JOINT_TYPES) + offset for leg in range(NUM_LEGS)]
