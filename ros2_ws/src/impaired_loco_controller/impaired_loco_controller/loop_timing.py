"""Timing of the 50 Hz control loop beyond its deadlines (impaired_loco.deadlines), free of ROS: phase alignment
to the state stream, rate meter.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np


class PhaseAligner:
    """Keeps the control grid just behind the joint-state stream, so each step uses a state fresh off the bus.

    With a sensor stream at period P and the grid at an arbitrary phase, the state a step uses is up to P
    old (4-5 ms for a 200-250 Hz sim bridge). The aligner nudges the grid so that the median age of the
    state at the start of a step stays within `target_age` +- `deadband`. The median over a few steps
    ignores single late messages; each correction is at most `max_shift`, so no period changes by more.
    From any starting phase the grid slides earlier until it sits behind the arrivals: an age above the band
    always means "earlier", and one period of sliding covers every phase.

    The band must lie above the smallest age the node can reach (the executor still handling the IMU and
    foot messages that follow each joint state, ~0.5 ms on a loaded machine): aiming below it makes the grid
    slide on past the arrivals, and the age jumps up by a whole sensor period.
    """

    def __init__(self, target_age: float = 7e-4, deadband: float = 2e-4, gain: float = 0.2, max_shift: float = 5e-5,
                 window: int = 9) -> None:
        self.target_age = target_age
        self.deadband = deadband
        self.gain = gain
        self.max_shift = max_shift
        self._ages: deque[float] = deque(maxlen=window)

    def correction(self, state_age: float) -> float:
        """Grid shift (s, negative = earlier) after a step that used a state `state_age` s old."""
        if not math.isfinite(state_age):
            return 0.0
        self._ages.append(state_age)
        error = float(np.median(self._ages)) - self.target_age
        if abs(error) <= self.deadband:
            return 0.0
        outside = error - math.copysign(self.deadband, error)
        return float(np.clip(-self.gain * outside, -self.max_shift, self.max_shift))


class RateMeter:
    """Events per second between two reads (the loop rate in each diagnostics period)."""

    def __init__(self, now: float) -> None:
        self._count = 0
        self._since = now

    def tick(self) -> None:
        self._count += 1

    def read(self, now: float) -> float:
        """Rate since the previous read; resets the window."""
        elapsed = now - self._since
        rate = self._count / elapsed if elapsed > 0 else math.nan
        self._count, self._since = 0, now
        return rate
