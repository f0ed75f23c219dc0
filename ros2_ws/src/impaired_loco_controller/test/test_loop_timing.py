"""Unit tests of the control loop's phase alignment and rate meter (loop_timing.py); its deadlines: tests/test_deadlines.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impaired_loco_controller.loop_timing import PhaseAligner, RateMeter

PERIOD = 0.02


def test_phase_aligner_brings_the_grid_just_behind_a_250_hz_state_stream():
    """Sensor messages every 4 ms from t = 0.0013; the grid starts 3.9 ms after an arrival (worst case)."""
    aligner = PhaseAligner()
    sensor_period, sensor_offset = 0.004, 0.0013
    deadline = sensor_offset + 0.0039
    shifts, ages = [], []
    for _ in range(300):
        last_arrival = sensor_offset + math.floor((deadline - sensor_offset) / sensor_period) * sensor_period
        age = deadline - last_arrival
        shift = aligner.correction(age)
        ages.append(age)
        shifts.append(shift)
        deadline += PERIOD + shift
    assert max(abs(s) for s in shifts) <= aligner.max_shift + 1e-12
    band = (aligner.target_age - aligner.deadband, aligner.target_age + aligner.deadband)
    assert all(band[0] - 1e-9 <= a <= band[1] + 1e-9 for a in ages[-50:])


def test_phase_aligner_holds_still_inside_its_band():
    """An age floor just above the band's lower edge must not make the grid slide on past the arrivals."""
    aligner = PhaseAligner()
    floor = aligner.target_age - aligner.deadband + 1e-4
    assert all(aligner.correction(floor) == 0.0 for _ in range(100))


def test_phase_aligner_ignores_a_single_late_message():
    aligner = PhaseAligner()
    for _ in range(20):
        aligner.correction(aligner.target_age)
    assert aligner.correction(0.004) == 0.0  # one state 4 ms old among fresh ones: no shift


def test_phase_aligner_ignores_a_missing_age():
    assert PhaseAligner().correction(math.nan) == 0.0


def test_rate_meter_counts_per_window():
    meter = RateMeter(now=0.0)
    for _ in range(50):
        meter.tick()
    assert meter.read(1.0) == pytest.approx(50.0)
    for _ in range(25):
        meter.tick()
    assert meter.read(2.0) == pytest.approx(25.0)
