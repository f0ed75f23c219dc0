"""Random joint masking scenarios and the progressive curriculum (the paper's Sec. III-B and III-D).

A scenario is (mask id, mode, onset): mask 0 is normal; mask k impairs motor index k-1 as `zero_torque`
(no actuator torque, no active damping) or `locked` (stiff hold at an angle). The curriculum levels add
knee-pitch (calf), hip-pitch (thigh), then hip-roll (hip) joints, in the paper's order of disturbance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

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


# Conditions the sampler keeps a score for: 0 = normal, 1 + 2 * joint + (mode is locked) = a fault.
NUM_CONDITIONS: int = 1 + 2 * spec.NUM_JOINTS
CONDITION_NAMES: tuple[str, ...] = ("normal",) + tuple(
    f"{joint} {mode}" for joint in spec.JOINT_SHORT_NAMES for mode in ("zero_torque", "locked"))


def condition_index(masks: np.ndarray, modes: np.ndarray) -> np.ndarray:
    """The condition of each (mask id, mode): 0 for normal, else 1 + 2 * joint + (mode is locked)."""
    masks = np.asarray(masks)
    return np.where(masks > 0, 2 * masks - 1 + (np.asarray(modes) == FaultMode.LOCKED), 0)


@dataclass
class FaultSampler:
    """Draws the faults the policy walks worst under more often (not in the paper).

    Each condition keeps a running average of its episodes' tracking error (horizontal velocity RMSE while the
    fault is in force, m/s; a fall counts as `fall_error`). A share `adaptive` of fault episodes picks its
    (joint, mode) in proportion to its cost (that error beyond normal walking's, plus `floor`), the rest
    uniformly, so no fault is ever left out; normal walking keeps its share of the level (one mask id of the
    level's). Why: fine-tuned under the transfer
    randomization, the policy forgot what the shipped one could do under a few hard faults (RR_thigh zero
    torque fell in 8 of 15 robustness-grid axes) while uniform draws gave each fault 1 episode in 26.
    """

    adaptive: float = 0.5
    smoothing: float = 0.02  # weight of one episode in its condition's average
    fall_error: float = 1.0  # m/s
    floor: float = 0.01  # m/s added to every fault's cost, so that one no worse than normal walking keeps a share
    error: np.ndarray = field(default_factory=lambda: np.full(NUM_CONDITIONS, 0.2))

    def update(self, conditions: np.ndarray, errors: np.ndarray) -> None:
        """Fold in finished episodes: their conditions and tracking errors (m/s, falls already counted)."""
        for c, e in zip(np.asarray(conditions), np.asarray(errors)):
            self.error[c] += self.smoothing * (min(float(e), self.fall_error) - self.error[c])

    def fault_probabilities(self, level: int) -> np.ndarray:
        """(NUM_CONDITIONS,) probabilities of each condition for a fault episode at `level` (normal: 0)."""
        fault_masks = level_masks(level)[1:]
        allowed = np.zeros(NUM_CONDITIONS, dtype=bool)
        allowed[2 * fault_masks - 1] = allowed[2 * fault_masks] = True  # zero torque, locked
        if not allowed.any():
            return allowed.astype(float)
        uniform = allowed / allowed.sum()
        score = np.where(allowed, self.cost() + self.floor, 0.0)
        return (1.0 - self.adaptive) * uniform + self.adaptive * score / score.sum()

    def cost(self) -> np.ndarray:
        """(NUM_CONDITIONS,) what each condition costs beyond normal walking: its error less normal walking's
        (never below 0). The randomization alone gives normal walking about 0.2 m/s (pushes, command changes,
        payloads), so the errors themselves differ little (0.20-0.36 m/s at iteration 450) and weighted the
        faults almost uniformly."""
        return np.maximum(self.error - self.error[0], 0.0)

    def state_dict(self) -> dict:
        return {"error": self.error.tolist()}

    def load_state_dict(self, state: dict) -> None:
        self.error = np.asarray(state["error"], dtype=np.float64)


def draw_scenarios(
    rng: np.random.Generator, n: int, level: int, episode_steps: int, p_onset_at_reset: float, control_dt: float,
    p_end: float = 0.0, duration_s: tuple[float, float] = (1.0, 6.0), sampler: FaultSampler | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Draw (mask id, mode, onset step, end step) for n episodes.

    Every mask id of the level is equally likely, each mode half of a joint's draws, unless a `sampler` picks the
    faults' (joint, mode) by difficulty (normal walking keeps its share either way). Onsets are at reset (step 0)
    with probability `p_onset_at_reset`, else uniform in [1 s, 75 % of the episode]. With probability `p_end` a
    fault ends U(duration_s) after its onset (the joint recovers); end step -1 = never.
    """
    masks = rng.choice(level_masks(level), size=n)
    modes = np.where(rng.random(n) < 0.5, FaultMode.ZERO_TORQUE, FaultMode.LOCKED).astype(np.int64)
    faulty = masks > 0
    if sampler is not None and faulty.any():
        picked = rng.choice(NUM_CONDITIONS, size=int(faulty.sum()), p=sampler.fault_probabilities(level))
        masks[faulty] = (picked + 1) // 2
        modes[faulty] = np.where(picked % 2 == 0, FaultMode.LOCKED, FaultMode.ZERO_TORQUE)
    modes[masks == 0] = FaultMode.NORMAL
    first = int(round(1.0 / control_dt))
    late = rng.integers(first, max(first + 1, int(0.75 * episode_steps)), size=n)
    onset = np.where(rng.random(n) < p_onset_at_reset, 0, late)
    onset[masks == 0] = -1
    duration = np.round(rng.uniform(*duration_s, size=n) / control_dt).astype(np.int64)
    end = np.where((rng.random(n) < p_end) & (masks > 0), np.maximum(onset, 0) + duration, -1)
    return masks, modes, onset, end
