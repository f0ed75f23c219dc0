"""Timing of the 50 Hz control loop, free of ROS: absolute-deadline scheduler, phase alignment, rate meter.

Deadlines are absolute (start + k * period), so a late wake-up or a slow step never shifts the steps after
it; a relative `sleep(period)` after each step drifts by the step's own duration every tick.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Tick:
    index: int  # step number since start
    deadline: float  # when the step was due
    woke: float  # when it actually started
    missed: int  # deadlines skipped or overrun since the previous tick (0 when on time)


class DeadlineLoop:
    """Sleep until absolute deadlines on a monotonic clock; count the ones it missed.

    A deadline counts as missed when the loop starts its step more than `miss_tolerance` after it. When the
    loop is more than a whole period late it does not run the skipped steps back to back (that would send a
    burst of commands computed from the same state): it counts them as missed and realigns to the grid.
    """

    def __init__(
        self,
        period: float,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
        spin: float = 2e-4,
        miss_tolerance: float | None = None,
    ) -> None:
        """
        Args:
            period: s between deadlines.
            spin: the last `spin` s before a deadline are busy-waited: time.sleep wakes up to ~0.1 ms late
                on a loaded Linux machine, a 0.2 ms spin costs 1 % of a core at 50 Hz.
            miss_tolerance: lateness (s) that counts as a missed deadline; default a tenth of the period.
        """
        self.period = period
        self._clock = clock
        self._sleep = sleep
        self._spin = spin
        self.miss_tolerance = period / 10.0 if miss_tolerance is None else miss_tolerance
        self._next: float | None = None
        self._index = 0
        self.missed_total = 0

    def start(self, at: float | None = None) -> None:
        self._next = self._clock() if at is None else at
        self._index = 0

    def shift(self, offset: float) -> None:
        """Move every later deadline by `offset` s (phase alignment); the grid stays absolute."""
        if self._next is not None:
            self._next += offset

    def wait(self) -> Tick:
        """Block until the next deadline; return what happened."""
        if self._next is None:
            self.start()
        deadline = self._next
        remaining = deadline - self._clock()
        if remaining > self._spin:
            self._sleep(remaining - self._spin)
        now = self._clock()
        while now < deadline:
            now = self._clock()
        late = now - deadline
        skipped = int(late // self.period)
        missed = skipped + (1 if late - skipped * self.period > self.miss_tolerance else 0) if late > 0 else 0
        # Wait for the first grid point after `now`, not for the skipped ones.
        self._next = deadline + (skipped + 1) * self.period
        tick = Tick(index=self._index, deadline=deadline + skipped * self.period, woke=now, missed=missed)
        self._index += 1 + skipped
        self.missed_total += missed
        return tick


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
