"""Absolute deadlines for the stack's fixed-rate loops (the 50 Hz policy step, the 500 Hz hardware bridge, the
simulator's physics), free of ROS.

Deadlines are start + k * period: a late wake-up or a slow step never shifts the steps after it (a relative
`sleep(period)` after each step drifts by the step's own duration every tick). The last `spin_s` before a
deadline are busy-waited, since time.sleep wakes up to ~0.1 ms late on a loaded Linux machine. A loop that is
`max_lag` or more behind does not run the deadlines it missed back to back (a burst of steps computed from one
state, or of commands sent at once): it skips them, counts them, and goes on on the same grid. Below `max_lag`
it catches up, which the simulator wants (its time must keep up with the wall clock) up to a limit.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Tick:
    index: int  # deadlines since start, skipped ones included
    deadline: float  # when this step was due (the latest grid point reached, after a skip)
    woke: float  # when it started
    missed: int  # deadlines skipped, plus this one if it started more than `miss_tolerance` after it


class DeadlineClock:
    """Waits for deadlines start + k * period on `clock`; counts what it skipped and what started late."""

    def __init__(
        self,
        period: float,
        spin_s: float = 0.0,
        max_lag: float | None = None,
        miss_tolerance: float | None = None,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        """
        Args:
            period: s between deadlines.
            spin_s: the last `spin_s` s before each deadline are busy-waited (0: sleep only).
            max_lag: lateness (s) from which missed deadlines are skipped; default one period.
            miss_tolerance: lateness (s) that counts a deadline as missed; default a tenth of the period.
        """
        self.period, self.spin_s = period, spin_s
        self.max_lag = period if max_lag is None else max_lag
        self.miss_tolerance = period / 10.0 if miss_tolerance is None else miss_tolerance
        self._clock, self._sleep = clock, sleep
        self._next: float | None = None
        self._index = 0
        self.missed_total = 0  # deadlines missed (skipped, or started beyond the tolerance)
        self.skipped_total = 0  # deadlines skipped, not run
        self.skips = 0  # times the loop fell `max_lag` behind and skipped

    def start(self, at: float | None = None) -> None:
        """The first deadline is `at` (default: now); the rest follow it every period."""
        self._next = self._clock() if at is None else at
        self._index = 0

    def shift(self, offset: float) -> None:
        """Move every later deadline by `offset` s (phase alignment); the grid stays absolute."""
        if self._next is not None:
            self._next += offset

    def wait(self, stop: threading.Event | None = None) -> Tick | None:
        """Block until the next deadline and say how it went; None as soon as `stop` is set (then at once)."""
        if self._next is None:
            self.start()
        deadline = self._next
        remaining = deadline - self._clock() - self.spin_s
        if remaining > 0.0:
            if stop is None:
                self._sleep(remaining)
            elif stop.wait(remaining):
                return None
        if stop is not None and stop.is_set():
            return None
        now = self._clock()
        while now < deadline:
            now = self._clock()
        late = now - deadline
        skipped = int(late // self.period) if late >= self.max_lag else 0
        missed = skipped + (1 if late - skipped * self.period > self.miss_tolerance else 0)
        deadline += skipped * self.period
        self._next = deadline + self.period  # the first grid point after this one: the skipped ones are not run
        tick = Tick(index=self._index + skipped, deadline=deadline, woke=now, missed=missed)
        self._index += 1 + skipped
        self.missed_total += missed
        self.skipped_total += skipped
        self.skips += 1 if skipped else 0
        return tick
