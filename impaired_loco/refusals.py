"""Refusals logged once per period per cause, with how many there were. No ROS.

A rogue or broken publisher can send thousands of bad messages a second; logging each would flood the log and
cost the process its CPU. `RefusalLog.note` counts every refusal and returns a line only for the first of each
cause, then at most once per `period` with the count since the last line.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable


class RefusalLog:
    def __init__(self, what: str, period: float = 1.0, clock: Callable[[], float] = time.monotonic) -> None:
        """`what`: the thing refused, for the lines (e.g. '/joint_commands')."""
        self.what, self.period, self._clock = what, period, clock
        self.totals: Counter[str] = Counter()
        self._pending: Counter[str] = Counter()
        self._last: dict[str, float] = {}

    def note(self, cause: str, message: str) -> str | None:
        """Count one refusal; the line to log now, or None while this cause was logged less than a period ago."""
        now = self._clock()
        self.totals[cause] += 1
        self._pending[cause] += 1
        if now - self._last.get(cause, -float("inf")) < self.period:
            return None
        count, self._pending[cause], self._last[cause] = self._pending[cause], 0, now
        repeated = f" ({count} since the last line)" if count > 1 else ""
        return f"refused {self.what} [{cause}]{repeated}: {message}"
