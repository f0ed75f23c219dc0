"""The gait clock: a trot timing that the observation carries and the normal-gait rewards track.

The clock is not privileged: it is a function of time since the walk started, which the policy node counts
itself. Desired contact is smoothed with a normal CDF as in walk-these-ways (kappa = 0.07).
"""

from __future__ import annotations

import math

import numpy as np

GAIT_FREQUENCY: float = 2.5  # Hz, trot
# Phase offset per foot, robot leg order FR, FL, RR, RL: diagonal pairs FR+RL and FL+RR.
FOOT_PHASE_OFFSETS: np.ndarray = np.array([0.0, 0.5, 0.5, 0.0])
STANCE_FRACTION: float = 0.5
CONTACT_SMOOTHING: float = 0.07


def foot_phases(phase: np.ndarray) -> np.ndarray:
    """Per-foot phase in [0, 1) from the gait phase, shape (N,) -> (N, 4)."""
    return np.mod(phase[:, None] + FOOT_PHASE_OFFSETS[None, :], 1.0)


def clock_inputs(phase: np.ndarray) -> np.ndarray:
    """sin(2 pi phi_foot), the clock the policy observes, shape (N,) -> (N, 4)."""
    return np.sin(2.0 * np.pi * foot_phases(phase))


def desired_contact(phase: np.ndarray) -> np.ndarray:
    """Smoothed desired stance indicator in [0, 1] per foot: 1 in stance ([0, 0.5) of the foot phase)."""
    phi = foot_phases(phase)
    erf = np.vectorize(math.erf, otypes=[float])

    def cdf(x: np.ndarray) -> np.ndarray:
        return 0.5 * (1.0 + erf(x / (CONTACT_SMOOTHING * math.sqrt(2.0))))

    # Stance from 0 to 0.5, swing from 0.5 to 1, with smooth edges at both transitions (and at the wrap).
    stance = cdf(phi) * (1.0 - cdf(phi - STANCE_FRACTION)) + cdf(phi - 1.0) * (1.0 - cdf(phi - 1.0 - STANCE_FRACTION))
    return np.clip(stance, 0.0, 1.0)


def swing_progress(phase: np.ndarray) -> np.ndarray:
    """0 at lift-off, 1 at mid-swing, 0 at touchdown; 0 during stance. Shape (N,) -> (N, 4)."""
    phi = foot_phases(phase)
    swing = np.clip((phi - STANCE_FRACTION) / (1.0 - STANCE_FRACTION), 0.0, 1.0)
    return np.where(phi >= STANCE_FRACTION, np.sin(np.pi * swing), 0.0)
