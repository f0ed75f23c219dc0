"""hw_bridge_node as a process, through the official SDK, against a fake Go1 that records every LowCmd.

Topics and services of docs/INTERFACES.md, starting in damping, stand-up, handover, the command watchdog when
the command publisher is SIGKILLed, e-stop latch, NaN commands, bad and missing LowStates, faults, power
protection. The CAN transport runs the same node in-process over python-can's virtual bus.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import threading
import time
from pathlib import Path

import can
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from impaired_loco_interfaces.msg import FaultState, FootContacts, LowState
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState

from fake_go1 import FlipBit, Reseal, Resize
from hw_bridge_rig import (
    RT,
    Probe,
    descends_the_stop_ladder,
    is_damping,
    random_domain,
    retry_after_rig_stall,
    stand_up,
    stop,
)
from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode
from impaired_loco.threads import for_each_thread

from go1_hw_bridge import settings
from go1_hw_bridge.hw_bridge_node import JITTER_TARGET
from go1_hw_bridge.can_motor_emulator import MitMotorEmulator
from go1_hw_bridge.supervisor import SupervisorConfig

pytestmark = [pytest.mark.integration, pytest.mark.slow]
N = spec.NUM_JOINTS
FL_CALF = spec.resolve_joint("FL_calf").index


def enable(probe) -> None:
    deadline = time.monotonic() + 30.0  # discovery of a new publisher takes seconds on a loaded machine
    while True:  # the publisher's first messages need discovery first
        try:
            response = probe.call("/hw_bridge/enable_commands", timeout=10.0)
        except TimeoutError:
            # A loaded machine can lose a service response (FastDDS); the bridge's mode says whether it was taken
            # (a second request would be refused once it follows commands).
            if probe.bridge_status()[2].get("mode") == "command":
                return
            assert time.monotonic() < deadline, "enable_commands never answered"
            continue
        if response.success:
            return
        assert time.monotonic() < deadline, response.message
        time.sleep(0.2)



def follow(probe, fake) -> None:
    """enable_commands, then check that the bridge sends the publisher's gains half a second on."""
    def attempt() -> dict[str, str] | None:
        enable(probe)
        time.sleep(0.5)
        if fake.commands[-1][1].kp[0] == spec.POLICY_KP:
            return None
        values = probe.wait_bridge_status(lambda _l, _m, v: v["mode"] == "damping")[2]
        stand_up(probe, attempts=3)
        return values

    retry_after_rig_stall(probe, attempt)


# The rate test's window (s) and floors. The loop's requirement is 500 Hz (benchmarks/hw_bridge.json measures it).
# Floors of 400 Hz over 3 s and 0.7 of the cycles reading a state fail a loop that skips one cycle in five, or one
# that reads only every other state (measured: 0.85-0.93 of the cycles read a state next to a training run or two
# busy loops at normal priority, 0.99 at SCHED_FIFO beside a load average of 26). The bridge runs SCHED_FIFO as on
# the robot where this user may (RT); without that permission the other jobs on these two cores take cycles from
# it (398 Hz in a whole `make test` next to two busy loops, once 293 Hz in a clean-clone run). What they take is
# measured, not allowed for by a lower floor: the kernel counts the time the loop thread waited for a CPU while
# runnable (LoopThreadWaits), and the rate floor holds over the time it was not kept waiting.
# ROS_PYTHON_CHECK_FIELDS costs the loop little: 4.5 us per LowState, 0.2 % of a core.
RATE_WINDOW = 3.0
LOOP_RATE_FLOOR = 400.0  # Hz, over the time the loop thread was not waiting for a CPU
STATE_FRACTION_FLOOR = 0.7  # of the loop's cycles that read and publish a state
FLOOD_RATE_MIN = 495.0  # Hz: issue 25's target for the loop under a command flood
FLOOD_GAP_MAX = 0.005  # s: and the longest time between two LowCmds
STATE_TOPICS = ("/joint_states", "/imu/data", "/foot_contacts")  # for tools, at loop.state_topics_rate
TOOLS_RATE = settings.HwBridgeConfig().loop.state_topics_rate


class LoopThreadWaits:
    """How long the bridge's threads waited for a CPU while runnable: the kernel's run-queue time of each
    (/proc/PID/task/TID/schedstat: ns on a CPU, ns waiting for one, timeslices), sampled every 5 ms on both the
    system clock that stamps the bridge's diagnostics and the monotonic one of the fake Go1's arrival times; for
    the loop thread alone (the one that runs most often: 500 times a second, the executor and DDS threads wake for
    messages only) and for all of them (the loop also waits for a thread that holds the GIL or its cycle lock)."""

    PERIOD = 0.005  # s between samples

    def __init__(self, pid: int) -> None:
        tasks = Path(f"/proc/{pid}/task")
        slices = {t.name: int((t / "schedstat").read_text().split()[2]) for t in tasks.iterdir()}
        self._files = [tasks / name / "schedstat" for name in slices]
        self._loop = self._files.index(tasks / max(slices, key=slices.get) / "schedstat")
        self._samples: list[tuple[float, float, float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()

    def _sample(self) -> None:
        while not self._stop.wait(self.PERIOD):
            try:
                waits = [int(f.read_text().split()[1]) * 1e-9 for f in self._files]
            except OSError:
                return  # the bridge has exited (or one of its threads: the window is over by then)
            self._samples.append((time.monotonic(), time.time(), waits[self._loop], sum(waits)))

    def started(self, clock: int = 1) -> float:
        """Time of the first sample on the system clock (`clock` 1) or the monotonic one (0); inf before it."""
        return self._samples[0][clock] if self._samples else float("inf")

    def wait_past(self, t: float, clock: int = 1, timeout: float = 2.0) -> None:
        """Return once a sample is later than t (a starved sampler thread may lag behind)."""
        deadline = time.monotonic() + timeout
        while not (self._samples and self._samples[-1][clock] > t) and time.monotonic() < deadline:
            time.sleep(self.PERIOD)

    def waited(self, t0: float, t1: float, clock: int = 1, threads: str = "loop") -> float:
        """s the loop thread (`threads` "loop") or all of them together ("all") waited for a CPU between times t0
        and t1 of the system clock (`clock` 1) or the monotonic one (0), interpolated between samples."""
        columns = list(zip(*list(self._samples)))
        times, waits = np.array(columns[clock]), np.array(columns[2 if threads == "loop" else 3])
        assert times[0] <= t0 and t1 <= times[-1], "the sampler does not cover the window"
        return float(np.interp(t1, times, waits) - np.interp(t0, times, waits))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)


@contextlib.contextmanager
def probe_at_realtime_priority():
    """This test process, the probe's DDS threads with it, at the rig's SCHED_FIFO while it counts what the bridge
    publishes: at normal priority next to a load average of 10 it received 941 of the 1980 /low_state messages the
    bridge published in 4 s (the middleware's receive threads were not run in time and the transport dropped the
    rest), and the test measured itself instead of the bridge."""
    if RT:
        for_each_thread(lambda tid: os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(RT)))
    try:
        yield
    finally:
        for_each_thread(lambda tid: os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0)))


def test_publishes_the_robot_state_and_starts_in_damping(rig):
    fake, probe, launch, _ = rig
    probe.count(LowState, "/low_state")
    probe.count(JointState, "/joint_states")
    probe.count(Imu, "/imu/data")
    probe.count(FootContacts, "/foot_contacts")
    bridge = launch(f"loop.realtime_priority:={RT}")
    waits = LoopThreadWaits(bridge.pid)
    deadline = time.monotonic() + 20.0
    while not all(probe.counts[topic] for topic in ("/low_state", *STATE_TOPICS)):  # discovery
        assert time.monotonic() < deadline, f"no state topics: {dict(probe.counts)}"
        time.sleep(0.1)
    # One window between two of the bridge's diagnostics (1 Hz), RATE_WINDOW s or more apart, for the loop's own
    # cycle count and the messages stamped in it: what the bridge did, not what this loaded test process saw in
    # a fixed sleep (a 1 s sleep here once counted 250 messages).
    with probe_at_realtime_priority():
        mark, deadline = probe.diagnostics_seen(), time.monotonic() + 20.0
        while True:
            statuses = [st for st in probe.bridge_statuses(mark) if st[0] >= waits.started()]
            later = [st for st in statuses if st[0] >= statuses[0][0] + RATE_WINDOW] if statuses else []
            if later:
                break
            assert time.monotonic() < deadline, f"{len(statuses)} hw_bridge statuses in 20 s"
            time.sleep(0.1)
        (t0, _, _, first), (t1, level, message, values) = statuses[0], later[0]
        for topic in ("/low_state", *STATE_TOPICS):  # messages stamped before t1 may still be on their way here
            probe.wait_for_stamp(topic, t1)
    window = t1 - t0
    waits.wait_past(t1 + waits.PERIOD)
    waited = waits.waited(t0, t1)
    waits.close()

    def grew(key: str) -> int:
        return round(float(values.get(key, 0)) - float(first.get(key, 0)))

    cycles = grew("cycles")
    read = cycles - grew("cycles_without_state")  # deadline cycles that read a LowState (all valid here)
    low = probe.stamped_between("/low_state", t0, t1)
    published = {topic: probe.stamped_between(topic, t0, t1) for topic in STATE_TOPICS}
    report = (f"over {window:.2f} s: loop {cycles / window:.0f} Hz ({grew('skipped_cycles')} cycles skipped; "
              f"the loop thread waited {waited * 1e3:.0f} ms for a CPU: {cycles / (window - waited):.0f} Hz over "
              f"the rest; realtime {values['realtime']}), {read} states read, /low_state {low}, published {published}")
    print(report)
    # The loop, by its own count, over the time the machine let it run: 500 Hz less what it loses by itself.
    assert cycles / (window - waited) >= LOOP_RATE_FLOOR, report
    # Every deadline of the window either run or counted as skipped (the schedule is kept, nothing silently lost).
    assert abs(cycles + grew("skipped_cycles") - window / spec.LOWLEVEL_DT) <= 0.01 * window / spec.LOWLEVEL_DT, report
    if RT:  # its own period statistics (the last 5 s) at SCHED_FIFO, where the machine takes next to nothing
        assert float(values["rate_hz"]) >= LOOP_RATE_FLOOR, (values["rate_hz"], report)
    # Each state read is published once on /low_state. Not exactly: the diagnostics read the counters and take
    # their stamp a few Python statements apart, while the loop thread runs on (more under load).
    assert abs(low - read) <= max(5, 0.03 * read), report
    assert low >= STATE_FRACTION_FLOOR * cycles, report
    # The tool topics carry the first state of each 1/TOOLS_RATE slot of the stamps that has one: a loaded
    # machine leaves some slots without a state (measured: 180 of 199 in a clean-clone run).
    slots = {math.floor(t * TOOLS_RATE + 1e-6) for t in list(probe.stamps["/low_state"]) if t0 < t <= t1}
    for topic, n in published.items():
        assert abs(n - len(slots)) <= max(3, 0.02 * len(slots)), f"{topic}: {len(slots)} slots; {report}"
    js = probe.latest["/joint_states"]
    assert tuple(js.name) == spec.JOINT_NAMES
    np.testing.assert_allclose(js.position, spec.DEFAULT_JOINT_POS, rtol=1e-6)
    feet = probe.latest["/foot_contacts"]
    assert list(feet.force) == [31.0] * 4 and list(feet.contact) == [True] * 4
    assert probe.latest["/imu/data"].header.frame_id == "imu"
    # The level the bridge's own jitter figure calls for: WARN for the period jitter alone (this machine shares its
    # two cores with other work), else OK.
    assert values["mode"] == "damping", message
    jittery = float(values["period_jitter_p99_ms"]) > JITTER_TARGET * 1e3
    assert level == (DiagnosticStatus.WARN if jittery else DiagnosticStatus.OK), message
    assert message.startswith("damping; period jitter p99") == jittery, message
    assert all(is_damping(c) for _, c in list(fake.commands))


def test_stand_up_then_follow_commands_and_sigkill_of_the_publisher_descends_the_stop_ladder(rig):
    fake, probe, launch, publisher = rig
    # The ladder's 150 ms to the crouch is the bridge's to keep: as on the robot, at SCHED_FIFO (at normal priority
    # beside a load average of 13 the crouch reached the fake Go1 279 ms after the kill).
    launch(f"loop.realtime_priority:={RT}")
    assert not probe.call("/hw_bridge/enable_commands").success  # nothing to follow yet
    stand_up(probe)
    fake.wait_until(time.monotonic())  # the fake Go1 has read what the bridge sent up to now
    assert fake.commands[-1][1].kp[0] == spec.STAND_KP
    pub = publisher("--rate", "50")
    follow(probe, fake)
    t_kill = time.monotonic()
    os.kill(pub.pid, signal.SIGKILL)
    descends_the_stop_ladder(fake, t_kill, spec.POLICY_KP)
    _, message, values = probe.wait_bridge_status(lambda _l, _m, v: v["last_event"] == "lie_down done: damping")
    assert values["mode"] == "damping" and int(values["command_timeouts"]) == 1, message


def test_a_late_publisher_is_held_then_followed_again(rig):
    """The stop ladder's hold rung at the node: the followed publisher stopped (SIGSTOP) for 155 ms, the longest
    stall this machine's processes were measured to have (benchmarks/stall.json: 134 ms) and some of a period, then
    let go on: a gap of 155-175 ms, past the 150 ms the 0.05 s hold allowed. The bridge held its last command past
    the 100 ms timeout and followed it again, with no crouch sent in between."""
    fake, probe, launch, publisher = rig
    launch(f"loop.realtime_priority:={RT}")
    stand_up(probe)
    pub = publisher("--rate", "50")
    if RT:  # its own stall is the test's 130 ms, not what the load adds to it
        for task in Path(f"/proc/{pub.pid}/task").iterdir():
            os.sched_setscheduler(int(task.name), os.SCHED_FIFO, os.sched_param(RT))
    follow(probe, fake)
    before = probe.bridge_status()[2]
    t_stop = time.monotonic()
    os.kill(pub.pid, signal.SIGSTOP)
    time.sleep(0.155)
    os.kill(pub.pid, signal.SIGCONT)
    _, message, values = probe.wait_bridge_status(
        lambda _l, _m, v: int(v.get("late_commands_resumed", 0)) > int(before.get("late_commands_resumed", 0))
        or v["mode"] != "command", timeout=10.0)
    assert values["mode"] == "command" and "back after" in values["last_event"], message
    assert int(values["command_timeouts"]) == int(before.get("command_timeouts", 0)) + 1, message
    fake.wait_until(time.monotonic())
    assert all(c.kp[0] == spec.POLICY_KP and not is_damping(c) for _, c in fake.since(t_stop)), \
        "a crouch or damping was sent while the publisher was late"
    print(f"late publisher: {values['last_event']}")


def test_a_flood_of_commands_from_the_followed_publisher_costs_the_loop_nothing(rig):
    """Issue 25: ~4.5 kHz of valid /joint_commands stopped the LowCmd stream for 26-53 ms and once damped it. The
    bridge takes one command per loop period (COMMAND_TAKE_GAP) and lets DDS drop the rest."""
    fake, probe, launch, publisher = rig
    bridge = launch(f"loop.realtime_priority:={RT}")  # as on the robot
    stand_up(probe)
    # Bursts of 50 back to back every 10 ms: a flood at 5 kHz that a loaded machine cannot thin out by waking the
    # publisher late (at one message per tick, a load average of 15 let it send 23-116 a second).
    publisher("--rate", "100", "--burst", "50")
    enable(probe)
    waits = LoopThreadWaits(bridge.pid)
    time.sleep(0.05)
    # Two of the bridge's 1 Hz statuses 3 s or more apart: its own counts over that window.
    mark, m0, deadline = probe.diagnostics_seen(), time.monotonic(), time.monotonic() + 20.0
    while True:
        # Statuses stamped after the sampler's first sample: on a loaded machine one stamped before it can arrive
        # after the mark, and its window would start where nothing was measured.
        statuses = [st for st in probe.bridge_statuses(mark) if st[0] >= waits.started()]
        later = [st for st in statuses if st[0] >= statuses[0][0] + 3.0] if statuses else []
        if later:
            break
        assert time.monotonic() < deadline, f"{len(statuses)} hw_bridge statuses in 20 s"
        time.sleep(0.1)
    m1 = time.monotonic()
    (t0, _, _, first), (t1, _, message, values) = statuses[0], later[0]
    window = t1 - t0

    def grew(key: str) -> int:
        return round(float(values.get(key, 0)) - float(first.get(key, 0)))

    fake.wait_until(m1)  # the LowCmds (their arrival on this clock) over about the same window
    waits.wait_past(t1 + waits.PERIOD)
    waits.wait_past(m1 + waits.PERIOD, clock=0)
    waited = waits.waited(t0, t1)
    judged_from = max(m0, waits.started(clock=0) + waits.PERIOD)  # gaps are judged only where the sampler saw them
    arrivals = np.array([t for t, _ in fake.since(m0) if judged_from <= t <= m1])
    gaps = np.diff(arrivals)
    # A LowCmd gap over the target is the bridge's unless its threads were kept waiting for a CPU for the excess
    # (measured from a sample before the gap to one after it; the loop waits for the GIL's or its lock's holder).
    long_gaps = [(float(a), float(g), waits.waited(a - waits.PERIOD, a + g + waits.PERIOD, clock=0, threads="all"))
                 for a, g in zip(arrivals[:-1], gaps) if g > FLOOD_GAP_MAX]
    unexplained = [(round(g * 1e3, 1), round(w * 1e3, 1)) for _, g, w in long_gaps if w < g - FLOOD_GAP_MAX]
    rate = grew("cycles") / (window - waited)
    report = (f"over {window:.1f} s: loop {grew('cycles') / window:.0f} Hz ({rate:.0f} Hz over the time its thread "
              f"did not wait {waited * 1e3:.0f} ms for a CPU), {grew('commands_received')} commands taken, "
              f"{grew('commands_throttled')} waited for, longest LowCmd gap {gaps.max() * 1e3:.1f} ms (bridge: "
              f"{values.get('send_gap_max_ms')} ms), {len(long_gaps)} over {FLOOD_GAP_MAX * 1e3:g} ms, "
              f"unexplained (gap, waited ms): {unexplained}; mode {values['mode']}: {message}")
    print(report)
    assert grew("commands_throttled") > 0, report  # it was a flood
    assert grew("commands_received") <= window / spec.LOWLEVEL_DT * 1.05 + 5, report  # one per period
    assert values["mode"] == "command" and grew("command_timeouts") == 0 and grew("state_timeouts") == 0, report
    # Issue 25's targets for the loop under a flood, the machine's share measured and taken out.
    assert rate >= FLOOD_RATE_MIN and not unexplained, report


def test_a_second_publisher_is_never_followed_and_stale_stamps_are_refused(rig):
    fake, probe, launch, publisher = rig
    launch()
    stand_up(probe)
    replay = publisher("--rate", "50", "--stamp-age", "2.0")  # a replayed bag: stamps two seconds old
    deadline = time.monotonic() + 30.0
    while int(probe.bridge_status()[2].get("stale_commands", 0)) == 0:
        assert time.monotonic() < deadline
    refused = probe.call("/hw_bridge/enable_commands")
    assert not refused.success and "/joint_commands" in refused.message
    stop(replay)
    first = publisher("--rate", "50")
    enable(probe)
    t_second = time.monotonic()
    second = publisher("--rate", "50", "--q-offset", "0.05")  # a rogue node joins
    # Its commands refused, the followed one's too (they cannot be told apart): the stop ladder, then damping.
    _, message, values = probe.wait_bridge_status(lambda _l, _m, v: v["mode"] != "command", timeout=30.0)
    assert int(values["foreign_commands"]) >= 1 and int(values["command_timeouts"]) >= 1, message
    _, message, values = probe.wait_bridge_status(lambda _l, _m, v: v["mode"] == "damping", timeout=10.0)
    assert values["last_event"] == "lie_down done: damping", message
    fake.wait_until(time.monotonic())
    rogue_q = spec.DEFAULT_JOINT_POS + 0.05
    assert not any(np.allclose(c.q[:N], rogue_q, atol=1e-3) for _, c in fake.since(t_second))  # never followed
    level, message, values = probe.bridge_status()
    assert "2 publishers" in message and level == DiagnosticStatus.WARN, message
    refused = probe.call("/hw_bridge/enable_commands")
    assert not refused.success and "several publishers" in refused.message
    stop(first)  # the operator stops the old one: the new one is the only source and can be chosen

    def choose_the_remaining_one() -> dict[str, str] | None:
        deadline = time.monotonic() + 30.0
        while not probe.call("/hw_bridge/enable_commands").success:
            assert time.monotonic() < deadline
        values = probe.bridge_status()[2]
        return None if values["mode"] == "command" and values["command_source"] != "none" else values

    retry_after_rig_stall(probe, choose_the_remaining_one, counters=("state_timeouts", "command_timeouts"))
    stop(second)


def test_estop_latches_damping_until_reset(rig):
    fake, probe, launch, _ = rig
    launch("inputs.estop_reset_authority:=[service]")  # released from the network: tests only (test_input_sources_node)
    stand_up(probe)
    assert probe.call("/estop").success
    t0 = time.monotonic()  # the bridge answered: the latch is set
    time.sleep(0.1)
    assert all(is_damping(c) for t, c in fake.since(t0 + 0.005))
    refused = probe.call("/hw_bridge/stand_up")
    assert not refused.success and "estop_reset" in refused.message
    level, message, values = probe.bridge_status()
    assert level == DiagnosticStatus.ERROR and "E-STOP" in message and values["estop"] == "true"
    assert probe.call("/estop_reset").success
    time.sleep(0.1)
    assert is_damping(fake.commands[-1][1])  # reset does not stand the robot up
    assert probe.call("/hw_bridge/stand_up").success


def test_nan_command_is_rejected_and_damps(rig):
    fake, probe, launch, publisher = rig
    launch()
    result: dict[str, str] = {}

    def attempt() -> dict[str, str] | None:
        stand_up(probe, attempts=3)
        # Five clean seconds, then NaN in FL_calf's q: enable_commands must have taken the publisher before the
        # NaN arrives, and discovering a new publisher takes seconds on a loaded machine.
        pub = publisher("--rate", "50", "--nan-after", "250")
        enable(probe)
        _, _, values = probe.wait_bridge_status(lambda _l, _m, v: v["mode"] == "damping", timeout=15.0)
        result.update(values)
        if int(values.get("invalid_commands", 0)) >= 1:
            return None
        stop(pub)  # damped before the NaN came
        return values

    retry_after_rig_stall(probe, attempt)
    assert "FL_calf" in result["last_event"], result
    assert is_damping(fake.commands[-1][1])


def test_bad_and_missing_low_states_are_counted_and_end_in_damping(rig):
    fake, probe, launch, _ = rig
    launch()
    stand_up(probe)
    mark = probe.diagnostics_seen()
    # Built when sent, from the state packet of then: each carries the current tick unless it is meant not to
    # (built earlier, the oversized one came out stale once the fake had answered on: the old flake).
    packets = (
        FlipBit(400, 0x04),  # bad CRC
        Resize(700),  # truncated: bad CRC
        Resize(907),  # oversized: cut to 807 bytes by recv, a valid state
        Reseal(755, (0).to_bytes(4, "little")),  # tick 0: older than any seen
    )
    for packet in packets * 3:
        fake.inject(packet)  # the fake sends each alone, once the bridge has read the one before
    expected = {"bad_crc": 6, "stale_state": 3}

    def counted(values) -> dict[str, int]:
        return {k: int(values.get(k, 0)) for k in expected}

    # The first status that has them all (one at most a second after the last was read); then exactly these.
    level, message, values = probe.wait_bridge_status(
        lambda level, message, values: all(n >= expected[k] for k, n in counted(values).items()), after=mark)
    assert counted(values) == expected, message
    assert level == DiagnosticStatus.WARN and values["mode"] == "hold", message  # a few bad packets: carry on
    fake.wait_injected()
    # A CRC-valid NaN joint position is a robot reporting the impossible: damping at once, counted.
    mark = probe.diagnostics_seen()
    fake.inject(Reseal(75 + 1, np.float32(np.nan).tobytes()))
    level, message, values = probe.wait_bridge_status(
        lambda level, message, values: int(values.get("invalid_non_finite", 0)) >= 1, after=mark)
    assert values["mode"] == "damping" and int(values["implausible_state_trips"]) == 1, message
    assert "FR_hip q is nan" in values["last_state_refusal"]
    # Counted from here: on a loaded machine the bridge (normal scheduling) can miss its watchdog once on its own.
    timeouts = int(values.get("state_timeouts", 0))
    mark = probe.diagnostics_seen()
    fake.replying = False  # the robot goes quiet
    level, message, values = probe.wait_bridge_status(lambda level, *_: level == DiagnosticStatus.ERROR, after=mark)
    assert "no robot state" in message and values["mode"] == "damping", message
    assert int(values["state_timeouts"]) == timeouts + 1  # one loss, not one per cycle
    fake.wait_until(time.monotonic())  # the fake Go1 has read what the bridge sent up to now
    assert is_damping(fake.commands[-1][1])
    mark = probe.diagnostics_seen()
    fake.replying = True
    level, message, values = probe.wait_bridge_status(lambda level, *_: level != DiagnosticStatus.ERROR, after=mark)
    assert values["mode"] == "damping"  # the state is back; nothing re-enables itself
    assert probe.call("/hw_bridge/stand_up").success


def test_the_state_watchdog_damps_at_the_robots_50_ms(rig):
    """The other tests run at the rig's state timeout (hw_bridge_rig.LOADED_MACHINE_STATE_TIMEOUT); this one at the
    robot's 50 ms: the robot goes quiet and the first damping LowCmd reaches it 50 ms after the last state, give or
    take a cycle, plus what the loop thread measurably waited for a CPU meanwhile."""
    fake, probe, launch, _ = rig
    bridge = launch(f"supervisor.state_timeout:={SupervisorConfig().state_timeout}", f"loop.realtime_priority:={RT}")
    stand_up(probe, attempts=3)  # a stall of this machine past 50 ms damps the stand-up, by design: again
    waits = LoopThreadWaits(bridge.pid)
    time.sleep(0.05)
    waits.wait_past(time.monotonic(), clock=0)  # sampling before the robot goes quiet
    t_quiet = time.monotonic()
    fake.replying = False
    t_damp = fake.first_since(t_quiet, is_damping, timeout=10.0)
    waits.wait_past(t_damp + waits.PERIOD, clock=0)
    delay, waited = t_damp - t_quiet, waits.waited(t_quiet, t_damp, clock=0)
    waits.close()
    print(f"robot quiet: damping reached it after {delay * 1e3:.1f} ms (the loop thread waited {waited * 1e3:.1f} ms)")
    timeout = SupervisorConfig().state_timeout
    assert timeout - 2 * spec.LOWLEVEL_DT <= delay <= timeout + 2 * spec.LOWLEVEL_DT + 0.005 + waited, delay
    assert not any(is_damping(c) for t, c in fake.since(t_quiet) if t < t_damp)
    _, message, values = probe.wait_bridge_status(lambda level, *_: level == DiagnosticStatus.ERROR)
    assert "no robot state" in message and values["mode"] == "damping", message


def test_faults_from_the_topic_are_enforced(rig):
    fake, probe, launch, _ = rig
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    faults = probe.node.create_publisher(FaultState, "/faults", qos)
    msg = FaultState()
    msg.mode[FL_CALF] = FaultMode.ZERO_TORQUE
    msg.lock_position[:] = math.nan
    msg.header.stamp = msg.onset[FL_CALF] = probe.node.get_clock().now().to_msg()
    faults.publish(msg)  # before the bridge exists: transient local delivers it on discovery
    launch("inputs.faults_source:=/hw_bridge_probe")  # the probe stands in for the fault manager
    stand_up(probe)
    cmd = fake.commands[-1][1]
    assert cmd.kp[FL_CALF] == 0.0 and cmd.kd[FL_CALF] == 0.0
    assert np.all(np.delete(cmd.kp[:N], FL_CALF) == spec.STAND_KP)
    assert probe.bridge_status()[2]["active_faults"] == "FL_calf zero_torque"


def test_power_protection_trips_to_damping(rig):
    fake, probe, launch, _ = rig
    launch()
    stand_up(probe)
    fake.set(dq=3.0, tau_est=30.0)  # 12 x 90 W = 1080 W > 900 W (factor 9)
    level, message, values = probe.wait_bridge_status(lambda _l, _m, v: v["mode"] == "damping")
    assert int(values["power_protect_trips"]) == 1 and "power" in message, message
    fake.wait_until(time.monotonic())
    assert is_damping(fake.commands[-1][1])


def test_can_transport_node_in_process():
    """The same node over the MIT CAN transport; motors emulated on a virtual bus in this process."""
    channel = f"hw_bridge_node_test_{os.getpid()}"
    domain = random_domain()
    probe = Probe(domain)
    bus = can.Bus(interface="virtual", channel=channel)
    emulator = MitMotorEmulator(bus, range(1, N + 1))
    stop_emulator = threading.Event()
    emulator_thread = threading.Thread(target=emulator.run, args=(stop_emulator,), daemon=True)
    emulator_thread.start()
    overrides = [
        Parameter("transport", value="can"), Parameter("can.interface", value="virtual"),
        Parameter("can.channels", value=[channel]), Parameter("can.joint_bus", value=[0] * N),
        Parameter("can.motor_ids", value=list(range(1, N + 1))),
        # Calibrated as on a robot: the motors' p = 0 is the lying pose (uncalibrated, p = 0 puts every calf at
        # 0 rad, outside its range: the plausibility gate would rightly refuse every state).
        Parameter("can.zero_offset", value=[float(v) for v in spec.LYING_JOINT_POS]),
        Parameter("supervisor.state_timeout", value=0.25),  # everything shares this process's GIL here
    ]
    from go1_hw_bridge.hw_bridge_node import HwBridgeNode

    node = HwBridgeNode(context=probe.context, parameter_overrides=overrides)
    executor = SingleThreadedExecutor(context=probe.context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    probe.count(LowState, "/low_state")
    probe.count(JointState, "/joint_states")
    probe.count(Imu, "/imu/data")
    try:
        deadline = time.monotonic() + 20.0
        while probe.counts["/low_state"] <= 50 or not probe.counts["/joint_states"]:
            assert time.monotonic() < deadline, f"state topics in 20 s: {dict(probe.counts)}"
            time.sleep(0.05)
        assert probe.counts["/imu/data"] == 0 and not probe.latest["/low_state"].imu_valid  # no IMU on a CAN bus
        assert not any(m.motor_mode for m in emulator.motors.values())  # never implicit
        assert probe.call("/hw_bridge/enter_motor_mode").success
        assert probe.call("/hw_bridge/stand_up").success
        time.sleep(2.5)
        q = np.array(probe.latest["/joint_states"].position)
        np.testing.assert_allclose(q, spec.DEFAULT_JOINT_POS, atol=0.1)  # the motors followed the ramp
        refused = probe.call("/hw_bridge/set_zero")
        assert not refused.success and "damping" in refused.message
        level, message, values = probe.bridge_status()
        assert values["mode"] == "hold" and values["motor_mode"] == "true", message
    finally:
        executor.shutdown(timeout_sec=5.0)
        spinner.join(5.0)
        node.close()
        node.destroy_node()
        stop_emulator.set()
        emulator_thread.join(10.0)  # before its bus closes: a recv or reply on a closed bus raises in the thread
        bus.shutdown()
        probe.close()
