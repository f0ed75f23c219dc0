"""Unit tests of the control loop's timing (loop_timing.py) on a simulated clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impaired_loco_controller.loop_timing import DeadlineLoop, PhaseAligner, RateMeter

PERIOD = 0.02


class FakeClock:
    """A clock that advances only by sleeping or by the work the test says a step did."""

    def __init__(self, wake_delay: float = 0.0) -> None:
        self.t = 100.0
        self.wake_delay = wake_delay  # how late every sleep returns, like a loaded OS

    def __call__(self) -> float:
        self.t += 1e-6  # reading the clock takes a little time, so the spin loop terminates
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt + self.wake_delay


def test_deadlines_are_absolute_whatever_each_step_costs():
    clock = FakeClock(wake_delay=5e-5)
    loop = DeadlineLoop(PERIOD, clock=clock, sleep=clock.sleep)
    loop.start(at=100.0)
    work = [0.001, 0.015, 0.0, 0.008, 0.012] * 20
    woke = []
    for cost in work:
        tick = loop.wait()
        woke.append(tick.woke)
        assert tick.missed == 0
        clock.t += cost
    # Every step starts within a few microseconds after 100 + k * period: no drift accumulates.
    lateness = np.array(woke) - (100.0 + PERIOD * np.arange(len(work)))
    assert np.all(lateness >= 0.0) and np.all(lateness < 2e-5)
    assert loop.missed_total == 0


def test_an_overrun_is_counted_and_skipped_steps_are_not_run_in_a_burst():
    clock = FakeClock()
    loop = DeadlineLoop(PERIOD, clock=clock, sleep=clock.sleep)
    loop.start(at=100.0)
    loop.wait()
    clock.t += 0.065  # one step took 65 ms: the deadlines at +20, +40 and +60 ms have passed
    tick = loop.wait()
    assert tick.missed == 3
    assert tick.deadline == pytest.approx(100.06)
    nxt = loop.wait()  # back on the grid at +80 ms, on time
    assert nxt.missed == 0 and nxt.deadline == pytest.approx(100.08) and nxt.index == 4
    assert loop.missed_total == 3


def test_small_lateness_counts_only_beyond_the_tolerance():
    clock = FakeClock()
    loop = DeadlineLoop(PERIOD, clock=clock, sleep=clock.sleep)
    loop.start(at=100.0)
    loop.wait()
    clock.t += PERIOD + 0.001  # 1 ms late: within the 2 ms tolerance
    assert loop.wait().missed == 0
    clock.t += PERIOD + 0.003  # 3 ms late
    assert loop.wait().missed == 1


def test_shift_moves_later_deadlines():
    clock = FakeClock()
    loop = DeadlineLoop(PERIOD, clock=clock, sleep=clock.sleep)
    loop.start(at=100.0)
    loop.wait()
    loop.shift(-1e-4)
    assert loop.wait().deadline == pytest.approx(100.0 + PERIOD - 1e-4)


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
