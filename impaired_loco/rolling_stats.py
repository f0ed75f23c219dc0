"""A fixed window of the last samples of one quantity, with percentiles: the timing statistics of both loops. No ROS.

The hardware bridge's 500 Hz loop (periods, latencies, cycle times) and the policy node's 50 Hz loop (inference,
latency, jitter) report percentiles over their last N samples in /diagnostics and the benchmarks. The window is a
preallocated array written in a ring, so that adding a sample allocates nothing and a read copies one array.
"""

from __future__ import annotations

import math

import numpy as np


class RollingStats:
    """The last `size` samples added; percentiles and values over what it holds."""

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"size must be >= 1, got {size}")
        self._data = np.zeros(size)
        self._added = 0

    def add(self, value: float) -> None:
        self._data[self._added % self._data.size] = value
        self._added += 1

    def __len__(self) -> int:
        return min(self._added, self._data.size)

    def values(self) -> np.ndarray:
        """The samples held, oldest first (a copy)."""
        if self._added <= self._data.size:
            return self._data[: self._added].copy()
        start = self._added % self._data.size
        return np.concatenate((self._data[start:], self._data[:start]))

    def percentile(self, q: float) -> float:
        """The q-th percentile (0..100) of the samples held; NaN before the first."""
        return float(np.percentile(self.values(), q)) if self._added else math.nan
