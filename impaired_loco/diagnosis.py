"""Joint-status diagnosis over time: the estimator's 13-way probabilities, step by step, to one stable answer.

The student's status head answers every control step from the last 0.6 s of observations; its argmax flickers
(a stumble looks like a weak knee for a step or two). What the robot reports, and what the evaluation scores,
is the output of `DiagnosisFilter`, the same code in both:

1. an exponential moving average of the probabilities with time constant `tau_s`;
2. hysteresis: the reported class changes only after another class has led the average for `hold_s`, and,
   when the change names an impaired joint, with an average probability of at least `confidence`. Going back
   to normal needs only the lead for `hold_s`.

The defaults were chosen on the shipped bundle's rollouts (`python -m impaired_loco.train.evaluate`), trading
false alarms in normal walking against detection latency; a bundle may carry its own in its metadata
(`diagnosis_filter`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impaired_loco import robot_spec as spec

NORMAL: int = 0  # class 0 = normal, class k = motor index k - 1 impaired


@dataclass(frozen=True)
class DiagnosisConfig:
    tau_s: float = 0.1  # s, time constant of the probability average
    hold_s: float = 0.1  # s a new class must lead before it is reported
    confidence: float = 0.6  # averaged probability a joint needs before it is named

    @classmethod
    def from_metadata(cls, metadata: dict) -> "DiagnosisConfig":
        values = metadata.get("diagnosis_filter") or {}
        return cls(**{k: float(v) for k, v in values.items() if k in cls.__dataclass_fields__})


class DiagnosisFilter:
    """Vectorized over `num_envs` (1 on the robot). `update` takes (N, 13) probabilities, returns (N,) classes."""

    def __init__(self, num_classes: int, num_envs: int = 1, cfg: DiagnosisConfig = DiagnosisConfig(),
                 dt: float = spec.CONTROL_DT) -> None:
        self.cfg = cfg
        self.alpha = 1.0 - float(np.exp(-dt / cfg.tau_s)) if cfg.tau_s > 0.0 else 1.0
        self.hold_steps = max(1, int(round(cfg.hold_s / dt)))
        self.num_classes = num_classes
        self.average = np.zeros((num_envs, num_classes))
        self.reported = np.zeros(num_envs, dtype=np.int64)
        self._candidate = np.zeros(num_envs, dtype=np.int64)
        self._lead_steps = np.zeros(num_envs, dtype=np.int64)
        self._fresh = np.ones(num_envs, dtype=bool)

    def reset(self, env_ids: np.ndarray | None = None) -> None:
        ids = slice(None) if env_ids is None else env_ids
        self.average[ids] = 0.0
        self.reported[ids] = NORMAL
        self._candidate[ids] = NORMAL
        self._lead_steps[ids] = 0
        self._fresh[ids] = True

    def update(self, status_prob: np.ndarray) -> np.ndarray:
        prob = np.asarray(status_prob, dtype=np.float64).reshape(self.average.shape)
        # The first reading after a reset starts the average instead of being diluted by zeros.
        self.average = np.where(self._fresh[:, None], prob, self.average + self.alpha * (prob - self.average))
        self._fresh[:] = False
        leader = self.average.argmax(axis=1)
        self._lead_steps = np.where(leader == self._candidate, self._lead_steps + 1, 1)
        self._candidate = leader
        lead_prob = self.average[np.arange(len(leader)), leader]
        confident = (leader == NORMAL) | (lead_prob >= self.cfg.confidence)
        switch = (leader != self.reported) & (self._lead_steps >= self.hold_steps) & confident
        self.reported = np.where(switch, leader, self.reported)
        return self.reported.copy()
