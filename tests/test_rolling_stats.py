"""impaired_loco.rolling_stats: the window keeps the last samples, oldest first, and its percentiles."""

import math

import numpy as np
import pytest

from impaired_loco.rolling_stats import RollingStats


def test_rolling_stats_keep_the_last_samples():
    stats = RollingStats(100)
    assert math.isnan(stats.percentile(50)) and len(stats) == 0 and stats.values().size == 0
    for v in range(1000):
        stats.add(float(v))
    assert len(stats) == 100
    assert stats.percentile(0) == 900.0 and stats.percentile(100) == 999.0
    assert stats.percentile(50) == pytest.approx(949.5)


def test_values_are_oldest_first_before_and_after_the_window_fills():
    stats = RollingStats(4)
    for v in (1.0, 2.0, 3.0):
        stats.add(v)
    np.testing.assert_array_equal(stats.values(), [1.0, 2.0, 3.0])
    for v in (4.0, 5.0, 6.0):
        stats.add(v)
    np.testing.assert_array_equal(stats.values(), [3.0, 4.0, 5.0, 6.0])
    stats.values()[0] = -1.0  # a copy: the window is unchanged
    assert stats.percentile(0) == 3.0


def test_a_window_needs_a_sample():
    with pytest.raises(ValueError):
        RollingStats(0)
