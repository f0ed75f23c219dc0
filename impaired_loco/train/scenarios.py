"""Random joint masking scenarios and the progressive curriculum (the paper's Sec. III-B and III-D).

A scenario is (mask id, mode, onset): mask 0 is normal; mask k impairs motor index k-1 as `zero_torque`
(no actuator torque, no active damping) or `locked` (stiff hold at an angle). The curriculum levels add
knee-pitch (calf), hip-pitch (thigh), then hip-roll (hip) joints, in the paper's order of disturbance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode

# Curriculum level -> joint types whose faults are drawn; level 0 is normal walking only.
LEVEL_JOINT_TYPES: tuple[tuple[str, ...], ...] = ((), ("calf",), ("calf", "thigh"), ("calf", "thigh", "hip"))
NUM_LEVELS: int = len(LEVEL_JOINT_TYPES)


def level_masks(level: int) -> np.ndarray:
    """Mask ids drawable at a curriculum level: 0 (normal) plus joint index + 1 for each included type."""
    joints = sorted(j for jt in LEVEL_JOINT_TYPES[level] for j in spec.joint_type_indices(jt))
    return np.array([0] + [j + 1 for j in joints], dtype=np.int64)


@dataclass
class Curriculum:
    """Algorithm 1: advance a level when the average reward over the current level passes its threshold.

    `thresholds[k]` is the reward (per second, averaged over the last `window` iterations) needed to go from
    level k to k + 1. A level lasts at least `min_iterations` so one lucky iteration cannot skip it.
    """

    thresholds: tuple[float, ...]
    window: int = 20
    min_iterations: int = 50
    level: int = 0
    max_level: int = NUM_LEVELS - 1
    _rewards: list[float] | None = None
    _iterations_at_level: int = 0

    def update(self, mean_reward_per_s: float) -> bool:
        """Feed one iteration's average reward; returns True when the level advanced."""
        self._rewards = (self._rewards or []) + [mean_reward_per_s]
        self._rewards = self._rewards[-self.window :]
        self._iterations_at_level += 1
        if (
            self.level < self.max_level
            and self._iterations_at_level >= self.min_iterations
            and len(self._rewards) == self.window
            and self.average > self.thresholds[self.level]
        ):
            self.level += 1
            self._rewards = []
            self._iterations_at_level = 0
            return True
        return False

    @property
    def average(self) -> float:
        return float(np.mean(self._rewards)) if self._rewards else float("nan")

    def state_dict(self) -> dict:
        return {"level": self.level, "rewards": list(self._rewards or []), "iterations": self._iterations_at_level}

    def load_state_dict(self, state: dict) -> None:
        self.level = int(state["level"])
        self._rewards = list(state["rewards"])
        self._iterations_at_level = int(state["iterations"])


def draw_scenarios(
    rng: np.random.Generator, n: int, level: int, episode_steps: int, p_onset_at_reset: float, control_dt: float,
    p_end: float = 0.0, duration_s: tuple[float, float] = (1.0, 6.0),
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Draw (mask id, mode, onset step, end step) for n episodes; all conditions of the level equally likely.

    Onsets are at reset (step 0) with probability `p_onset_at_reset`, else uniform in [1 s, 75 % of the episode].
    With probability `p_end` a fault ends U(duration_s) after its onset (the joint recovers); end step -1 = never.
    """
    masks = rng.choice(level_masks(level), size=n)
    modes = np.where(rng.random(n) < 0.5, FaultMode.ZERO_TORQUE, FaultMode.LOCKED).astype(np.int64)
    modes[masks == 0] = FaultMode.NORMAL
    first = int(round(1.0 / control_dt))
    late = rng.integers(first, max(first + 1, int(0.75 * episode_steps)), size=n)
    onset = np.where(rng.random(n) < p_onset_at_reset, 0, late)
    onset[masks == 0] = -1
    duration = np.round(rng.uniform(*duration_s, size=n) / control_dt).astype(np.int64)
    end = np.where((rng.random(n) < p_end) & (masks > 0), np.maximum(onset, 0) + duration, -1)
    return masks, modes, onset, end
