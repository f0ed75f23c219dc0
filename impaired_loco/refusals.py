"""Refusals logged once per period per cause, with how many there were. No ROS.

A rogue or broken publisher can send thousands of bad messages a second; logging each would flood the log and
cost the process its CPU. `RefusalLog.note` counts every refusal and returns a line only for the first of each
cause, then at most once per `period` with the count since the last line. `RefusalLog.recovered` does the same for
the end of a refused condition: a source alternating bad and good messages would otherwise log every recovery.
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
        self.recoveries: Counter[str] = Counter()
        self._pending: Counter[tuple[str, str]] = Counter()
        self._last: dict[tuple[str, str], float] = {}

    def _due(self, key: tuple[str, str]) -> int | None:
        """Count one occurrence of `key`; how many since its last line when a line is due now, else None."""
        now = self._clock()
        self._pending[key] += 1
        if now - self._last.get(key, -float("inf")) < self.period:
            return None
        count, self._pending[key], self._last[key] = self._pending[key], 0, now
        return count

    def note(self, cause: str, message: str) -> str | None:
        """Count one refusal; the line to log now, or None while this cause was logged less than a period ago."""
        self.totals[cause] += 1
        count = self._due(("refused", cause))
        if count is None:
            return None
        repeated = f" ({count} since the last line)" if count > 1 else ""
        return f"refused {self.what} [{cause}]{repeated}: {message}"

    def recovered(self, cause: str, message: str) -> str | None:
        """Count one end of a refused condition (`cause` gave way to valid input); the line to log now, or None
        while this cause's recovery was logged less than a period ago."""
        self.recoveries[cause] += 1
        count = self._due(("recovered", cause))
        if count is None:
            return None
        repeated = f" ({count} times since the last line)" if count > 1 else ""
        return f"{message}{repeated}"
