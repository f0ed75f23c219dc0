"""impaired_loco.deadlines on a simulated clock: the one deadline scheduler of the policy node (50 Hz), the
hardware bridge's loop (500 Hz, with a stop event) and the simulator's physics (catching up to 25 periods)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from impaired_loco.deadlines import DeadlineClock

PERIOD = 0.02


class FakeClock:
    """A clock that advances only by sleeping or by the work the test says a step did."""

    def __init__(self, wake_delay: float = 0.0) -> None:
        self.t = 100.0
        self.wake_delay = wake_delay  # how late every sleep returns, like a loaded OS
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        self.t += 1e-6  # reading the clock takes a little time, so the spin loop terminates
        return self.t

    def sleep(self, dt: float) -> None:
        self.sleeps.append(dt)
        self.t += dt + self.wake_delay


def clock_on(fake: FakeClock, **kwargs) -> DeadlineClock:
    return DeadlineClock(PERIOD, clock=fake, sleep=fake.sleep, **kwargs)


def test_deadlines_are_absolute_whatever_each_step_costs():
    fake = FakeClock(wake_delay=5e-5)
    clock = clock_on(fake, spin_s=2e-4)
    clock.start(at=100.0)
    work = [0.001, 0.015, 0.0, 0.008, 0.012] * 20
    woke = []
    for cost in work:
        tick = clock.wait()
        woke.append(tick.woke)
        assert tick.missed == 0
        fake.t += cost
    # Every step starts within a few microseconds after 100 + k * period: no drift accumulates.
    lateness = np.array(woke) - (100.0 + PERIOD * np.arange(len(work)))
    assert np.all(lateness >= 0.0) and np.all(lateness < 2e-5)
    assert clock.missed_total == 0 and clock.skipped_total == 0


def test_sleep_overshoot_is_not_carried_into_the_next_period():
    fake = FakeClock(wake_delay=3e-4)  # every sleep returns 0.3 ms late, no spin to take it out
    clock = clock_on(fake)
    clock.start(at=100.0 + PERIOD)
    for _ in range(3):
        clock.wait()
        fake.t += 0.001  # 1 ms of work per step
    assert fake.sleeps == pytest.approx([0.02, 0.0187, 0.0187], abs=1e-5)


def test_an_overrun_is_counted_and_skipped_steps_are_not_run_in_a_burst():
    fake = FakeClock()
    clock = clock_on(fake)
    clock.start(at=100.0)
    clock.wait()
    fake.t += 0.065  # one step took 65 ms: the deadlines at +20 and +40 ms are gone, +60 ms is late
    tick = clock.wait()
    assert tick.missed == 3 and tick.deadline == pytest.approx(100.06) and tick.index == 3
    nxt = clock.wait()  # back on the grid at +80 ms, on time
    assert nxt.missed == 0 and nxt.deadline == pytest.approx(100.08) and nxt.index == 4
    assert clock.missed_total == 3 and clock.skipped_total == 2 and clock.skips == 1


def test_small_lateness_counts_only_beyond_the_tolerance():
    fake = FakeClock()
    clock = clock_on(fake)
    clock.start(at=100.0)
    clock.wait()
    fake.t += PERIOD + 0.001  # 1 ms late: within the 2 ms tolerance
    assert clock.wait().missed == 0
    fake.t += PERIOD + 0.003  # 3 ms late
    assert clock.wait().missed == 1


def test_below_max_lag_the_loop_catches_up_beyond_it_skips():
    """The simulator's pacing: 0.1 s behind or less it runs its steps without sleeping (simulated time keeps
    up with the wall clock); after a longer stall it skips to the grid point now due."""
    fake = FakeClock()
    clock = clock_on(fake, max_lag=5 * PERIOD)
    clock.start(at=100.0)
    clock.wait()
    fake.t += 3.5 * PERIOD  # 70 ms behind: three deadlines due at once
    due = [clock.wait() for _ in range(4)]
    assert [t.index for t in due] == [1, 2, 3, 4] and fake.sleeps[-1] == pytest.approx(0.01, abs=1e-5)
    assert clock.skipped_total == 0
    fake.t += 0.51  # a stall
    tick = clock.wait()
    assert clock.skips == 1 and tick.deadline <= tick.woke < tick.deadline + PERIOD
    clock.wait()
    assert fake.sleeps[-1] == pytest.approx(tick.deadline + PERIOD - tick.woke, abs=1e-5)


def test_shift_moves_later_deadlines():
    fake = FakeClock()
    clock = clock_on(fake)
    clock.start(at=100.0)
    clock.wait()
    clock.shift(-1e-4)
    assert clock.wait().deadline == pytest.approx(100.0 + PERIOD - 1e-4)


def test_a_stop_ends_the_wait_at_once():
    clock = DeadlineClock(10.0, spin_s=0.0)  # the next deadline is 10 s away
    clock.start(at=time.perf_counter() + 10.0)
    stop = threading.Event()
    threading.Timer(0.05, stop.set).start()
    started = time.monotonic()
    assert clock.wait(stop) is None
    assert time.monotonic() - started < 5.0
