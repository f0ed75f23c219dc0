"""The low-level loop with a scripted transport: deadlines, overruns and skipping, express sends, errors."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections import Counter

import numpy as np
import pytest

from impaired_loco import robot_spec as spec

from go1_hw_bridge.errors import BadCrcError
from go1_hw_bridge.loop import SHUTDOWN_DAMPING_CYCLES, DeadlineClock, LoopConfig, LowLevelLoop
from go1_hw_bridge.safety import SafetyConfig, SafetyLayer
from go1_hw_bridge.signals import JointTargets, RobotState
from go1_hw_bridge.supervisor import Mode, Supervisor, SupervisorConfig

N = spec.NUM_JOINTS


class ScriptedTransport:
    """Answers every receive with a fresh standing state; records sends. `hook(kind)` may raise or sleep."""

    def __init__(self, hook=lambda kind: None) -> None:
        self.counters: Counter[str] = Counter()
        self.sent: list[tuple[float, JointTargets]] = []
        self.hook = hook
        self.lock = threading.Lock()

    def receive(self, now: float) -> RobotState:
        self.hook("receive")
        return RobotState(stamp=now, q=spec.DEFAULT_JOINT_POS.copy(), dq=np.zeros(N), tau_est=np.zeros(N))

    def send(self, targets: JointTargets) -> None:
        self.hook("send")
        with self.lock:
            self.sent.append((time.monotonic(), targets))

    def close(self) -> None:
        pass


def make_loop(transport, **config) -> tuple[LowLevelLoop, Supervisor, list]:
    sup = Supervisor(SupervisorConfig(), SafetyLayer(SafetyConfig()))
    published = []
    loop = LowLevelLoop(transport, sup, published.append, LoopConfig(**config))
    return loop, sup, published


def test_deadlines_are_absolute():
    t = [0.0]
    clock = DeadlineClock(0.002, 0.0, clock=lambda: t[0])
    stop = threading.Event()
    for k in range(1, 6):
        t[0] = 0.002 * k + 0.0005  # every cycle woken late and working: the schedule does not drift
        deadline, _ = clock.wait(stop)
        assert deadline == pytest.approx(0.002 * k)
        clock.end_cycle()
    assert clock.next_deadline == pytest.approx(0.012) and clock.overruns == 0


def test_a_long_cycle_is_an_overrun_and_skips_missed_deadlines():
    t = [0.0]
    clock = DeadlineClock(0.002, 0.0, clock=lambda: t[0])
    stop = threading.Event()
    t[0] = 0.002
    clock.wait(stop)
    t[0] = 0.0095  # the cycle took 7.5 ms: deadlines at 4, 6, 8 ms are gone
    clock.end_cycle()
    assert clock.overruns == 1 and clock.skipped == 3
    assert clock.next_deadline == pytest.approx(0.010)


def test_a_stop_ends_the_wait_at_once():
    clock = DeadlineClock(10.0, 0.0)  # the next deadline is 10 s away
    stop = threading.Event()
    threading.Timer(0.05, stop.set).start()
    started = time.monotonic()
    assert clock.wait(stop) is None
    assert time.monotonic() - started < 5.0


def test_loop_runs_near_rate_and_sends_damping_on_stop():
    transport = ScriptedTransport()
    loop, sup, published = make_loop(transport)
    started = time.monotonic()
    loop.start()
    time.sleep(0.3)
    deadlines = (time.monotonic() - started) / loop.clock.period
    loop.stop()
    stats = loop.stats()
    # The schedule, whatever the load: every deadline is run or counted as skipped, none twice. How many run is
    # the machine's: a normal-priority thread beside a load average of 17 ran 116 of 150 (skipped 33: 387 Hz by its
    # periods), at 20 once 57 of 146; a loop at the wrong rate or one that bursts to catch up fails the first line.
    ran, skipped = loop.counters["cycles"], loop.clock.skipped
    assert deadlines - 5 <= ran + skipped <= deadlines + 1, (ran, skipped, deadlines)
    assert ran >= deadlines / 4, (ran, deadlines)
    assert stats["rate_hz"] < 600.0
    assert 0.0 < stats["cpu_fraction"] < 1.0
    assert len(published) >= loop.counters["cycles"] - 1
    tail = [t for _, t in transport.sent[-SHUTDOWN_DAMPING_CYCLES:]]
    assert all(np.all(t.kp == 0.0) and np.all(t.kd == spec.DAMPING_KD) for t in tail)


def test_a_new_command_is_sent_at_once():
    transport = ScriptedTransport()
    loop, sup, _ = make_loop(transport, rate_hz=20.0)  # 50 ms between deadlines
    loop.start()
    try:
        time.sleep(0.06)  # one deadline cycle: the supervisor has a state
        cmd = JointTargets(spec.DEFAULT_JOINT_POS.copy(), np.zeros(N), np.full(N, 20.0), np.full(N, 0.5), np.zeros(N))
        sup.submit_command(cmd, time.monotonic())
        assert sup.request("enable_commands", time.monotonic())[0]
        for _ in range(3):
            t_in = time.monotonic()
            sup.submit_command(cmd, t_in)
            loop.express()
            time.sleep(0.005)
            with transport.lock:
                after = [t for t, targets in transport.sent if t >= t_in and np.all(targets.kp == 20.0)]
            assert after and after[0] - t_in < 0.02  # not the next deadline, up to 50 ms away (loaded machine)
        assert loop.counters["express_cycles"] >= 3
        assert loop.stats()["command_latency_p99"] < 0.02
    finally:
        loop.stop()


def test_transient_errors_are_counted_and_bugs_answered_with_damping():
    calls = Counter()

    def hook(kind):
        calls[kind] += 1
        if kind == "receive" and calls[kind] % 3 == 0:
            raise BadCrcError("scripted")
        if kind == "send" and calls[kind] == 5:
            raise RuntimeError("scripted bug")

    transport = ScriptedTransport(hook)
    errors = []
    sup = Supervisor(SupervisorConfig(), SafetyLayer(SafetyConfig()))
    loop = LowLevelLoop(transport, sup, lambda s: None, LoopConfig(), on_error=errors.append)
    loop.start()
    time.sleep(0.1)
    assert loop.alive
    loop.stop()
    assert transport.counters["bad_crc"] >= 5
    assert loop.counters["internal_errors"] == 1 and "scripted bug" in loop.last_error
    assert errors and "RuntimeError" in errors[0]
    # The error ended in damping the supervisor stays in: a mode it was in does not resume
    assert sup.mode is Mode.DAMPING and sup.counters["loop_errors"] == 1 and "scripted bug" in sup.last_event


def test_a_loop_error_while_following_commands_ends_in_damping_that_stays():
    armed, raised = threading.Event(), threading.Event()

    def hook(kind):
        if kind == "send" and armed.is_set() and not raised.is_set():
            raised.set()
            raise RuntimeError("scripted bug")

    transport = ScriptedTransport(hook)
    loop, sup, _ = make_loop(transport)
    loop.start()
    try:
        deadline = time.monotonic() + 30.0
        while sup.state is None:
            assert time.monotonic() < deadline
            time.sleep(0.005)
        cmd = JointTargets.hold(sup.state.q, 20.0, 0.5)
        sup.submit_command(cmd, time.monotonic())
        assert sup.request("enable_commands", time.monotonic())[0]
        armed.set()
        while not raised.is_set() or len(transport.sent) < 20:
            sup.submit_command(cmd, time.monotonic())
            assert time.monotonic() < deadline
            time.sleep(0.002)
        sent_before = len(transport.sent)
        while len(transport.sent) < sent_before + 20:  # fresh commands keep coming after the error
            sup.submit_command(cmd, time.monotonic())
            assert time.monotonic() < deadline
            time.sleep(0.002)
        assert sup.mode is Mode.DAMPING and sup.counters["loop_errors"] == 1
        with transport.lock:
            last = transport.sent[-1][1]
        assert np.all(last.kp == 0.0)  # damping, though fresh commands keep coming
    finally:
        loop.stop()


def test_config_validation():
    assert LoopConfig().problems() == []
    assert LoopConfig().rate_hz == pytest.approx(1.0 / spec.LOWLEVEL_DT)
    for bad in (dict(rate_hz=0.0), dict(spin_s=0.01), dict(stats_window=1), dict(cpu=-2), dict(cpu=os.cpu_count())):
        assert LoopConfig(**bad).problems(), bad
    assert LoopConfig(cpu=0).problems() == []


def test_cpu_affinity_pins_every_thread_of_the_process():
    # In a child process: pinning this one would leave the rest of the suite one core.
    script = (
        "import os, threading\n"
        "from go1_hw_bridge.loop import set_cpu_affinity\n"
        "threading.Thread(target=threading.Event().wait, args=(5,), daemon=True).start()\n"
        "assert set_cpu_affinity(0) is None\n"
        "print(sorted({frozenset(os.sched_getaffinity(int(t))) for t in os.listdir('/proc/self/task')}, key=len))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[frozenset({0})]"  # both threads, CPU 0 only
