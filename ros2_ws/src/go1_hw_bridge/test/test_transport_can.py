"""Transport can against the MIT motor emulator on python-can's virtual bus (one process): motor mode only
when asked, joint mapping, PD, and bad frames, bus errors and silent motors counted, never raised."""

from __future__ import annotations

import itertools
import threading
import time

import can
import numpy as np
import pytest

from impaired_loco import robot_spec as spec

from go1_hw_bridge.can_motor_emulator import MitMotorEmulator, main as emulator_main
from go1_hw_bridge.errors import ConfigError, TransportOpenError
from go1_hw_bridge.mit_protocol import MitReply, MitRanges, pack_reply
from go1_hw_bridge.safety import SafetyConfig, SafetyLayer
from go1_hw_bridge.signals import JointTargets
from go1_hw_bridge.supervisor import Mode, Supervisor, SupervisorConfig
from go1_hw_bridge.transport_can import CanConfig, MitCanTransport, bus_load

N = spec.NUM_JOINTS
_channels = itertools.count()


def one_bus_config(channel: str, **overrides) -> CanConfig:
    """All 12 motors, ids 1..12, on one virtual bus."""
    return CanConfig(interface="virtual", channels=(channel,), joint_bus=(0,) * N, motor_ids=tuple(range(1, N + 1)),
                     **overrides)


@pytest.fixture
def bench(request):
    """(transport, emulator, injector bus) on a fresh virtual channel; the emulator runs on a thread."""
    channel = f"hwb_test_{next(_channels)}"
    overrides = getattr(request, "param", {})
    emulator_bus = can.Bus(interface="virtual", channel=channel)
    emulator = MitMotorEmulator(emulator_bus, range(1, N + 1), zero_silence=0.1)
    stop = threading.Event()
    thread = threading.Thread(target=emulator.run, args=(stop,), daemon=True)
    thread.start()
    transport = MitCanTransport(one_bus_config(channel, **overrides))
    injector = can.Bus(interface="virtual", channel=channel)
    yield transport, emulator, injector
    stop.set()
    thread.join()
    transport.close()
    emulator_bus.shutdown()
    injector.shutdown()


def cycle(transport, targets, cycles=1, dt=0.002):
    state = None
    for _ in range(cycles):
        transport.send(targets)
        time.sleep(dt)
        state = transport.receive(time.monotonic()) or state
    return state


def cycle_until(transport, targets, condition, min_cycles=1, timeout=10.0, dt=0.002):
    """Cycle at least `min_cycles` times, then until `condition(state)` holds; the last state received.

    The emulator is a thread of this process: on a loaded machine it answers milliseconds (or more) after the
    frames went out, so what it did is waited for, with a deadline, not read after one fixed 2 ms sleep.
    """
    state = cycle(transport, targets, cycles=min_cycles, dt=dt)
    deadline = time.monotonic() + timeout
    while not condition(state):
        assert time.monotonic() < deadline, f"not within {timeout} s; last state: {state}"
        state = cycle(transport, targets, dt=dt) or state
    return state


def hold(q, kp=20.0, kd=1.0) -> JointTargets:
    return JointTargets(np.asarray(q, float), np.zeros(N), np.full(N, kp), np.full(N, kd), np.zeros(N))


def test_motors_answer_but_do_not_move_before_motor_mode(bench):
    transport, emulator, _ = bench
    state = cycle(transport, hold(np.full(N, 1.0)), cycles=20)
    assert state is not None  # every motor replied
    np.testing.assert_allclose(state.q, 0.0, atol=1e-3)
    assert not any(m.motor_mode for m in emulator.motors.values())


def test_enter_motor_mode_then_pd_moves_the_joints(bench):
    transport, emulator, _ = bench
    cycle(transport, hold(np.zeros(N)))
    assert transport.request_special("enter_motor_mode")[0]
    # One send carries the request to every motor (the sends after it are ordinary commands, which do not).
    cycle_until(transport, hold(np.zeros(N)), lambda _: all(m.motor_mode for m in emulator.motors.values()))
    # The emulated load moves in real time: 250 cycles (0.5 s or more) settle it; more if the emulator lags.
    state = cycle_until(transport, hold(np.full(N, 0.5)), lambda s: s is not None and np.allclose(s.q, 0.5, atol=0.05),
                        min_cycles=250)
    np.testing.assert_allclose(state.q, 0.5, atol=0.05)
    assert transport.request_special("exit_motor_mode")[0]
    cycle_until(transport, hold(np.zeros(N)), lambda _: not any(m.motor_mode for m in emulator.motors.values()))
    assert not any(m.motor_mode for m in emulator.motors.values())


@pytest.mark.parametrize("bench", [dict(direction=(-1.0,) * N, zero_offset=(0.3,) * N)], indirect=True)
def test_direction_and_zero_offset(bench):
    transport, emulator, _ = bench
    state = cycle_until(transport, hold(np.zeros(N)), lambda s: s is not None, min_cycles=3)
    np.testing.assert_allclose(state.q, 0.3, atol=1e-3)  # motor at 0 -> joint at the offset
    transport.request_special("enter_motor_mode")
    state = cycle_until(transport, hold(np.full(N, 0.5)), lambda s: s is not None and np.allclose(s.q, 0.5, atol=0.05),
                        min_cycles=250)
    np.testing.assert_allclose(state.q, 0.5, atol=0.05)
    np.testing.assert_allclose([m.p for m in emulator.motors.values()], -0.2, atol=0.05)  # p = -(0.5 - 0.3)


def test_set_zero_only_outside_motor_mode(bench):
    transport, emulator, _ = bench
    transport.request_special("enter_motor_mode")
    cycle(transport, hold(np.zeros(N)))
    ok, msg = transport.request_special("set_zero")
    assert not ok and "exit_motor_mode" in msg
    transport.request_special("exit_motor_mode")
    cycle(transport, hold(np.zeros(N)))
    assert transport.request_special("set_zero")[0]
    # Waited for, not read after one cycle: the emulator thread answered late in a busy-core run.
    cycle_until(transport, hold(np.zeros(N)), lambda _: emulator.counters["zeroed"] >= N)
    assert emulator.counters["zeroed"] == N  # once per motor
    assert not transport.request_special("dance")[0]


def test_bad_frames_are_counted(bench):
    transport, _, injector = bench
    r = MitRanges()
    good = pack_reply(MitReply(3, 0.1, 0.0, 0.0), r)
    for length in (0, 4, 5):  # no firmware replies with these lengths
        injector.send(can.Message(arbitration_id=0, data=good[:length], is_extended_id=False))
    injector.send(can.Message(arbitration_id=0, data=pack_reply(MitReply(99, 0.0, 0.0, 0.0), r), is_extended_id=False))
    injector.send(can.Message(arbitration_id=0x55, data=good, is_extended_id=False))  # not the master id
    injector.send(can.Message(arbitration_id=0, data=good, is_extended_id=True))
    injector.send(can.Message(is_error_frame=True))
    injector.send(can.Message(arbitration_id=0, data=pack_reply(MitReply(4, 0.0, 0.0, 0.0, 95.0, error=1), r, 8),
                              is_extended_id=False))
    transport.receive(time.monotonic())
    c = transport.counters
    assert c["bad_length"] == 3 and c["unknown_id"] == 3 and c["bus_errors"] == 1 and c["motor_faults"] == 1
    assert transport.last_error == "FL_hip: over-temperature"  # id 4 = motor index 3


class FlakyBus(can.BusABC):
    """A virtual bus whose send and recv fail now and then, as a bus-off or a full queue does."""

    def __init__(self, channel: str) -> None:
        self._bus = can.Bus(interface="virtual", channel=channel)
        self._sends = 0
        self._recvs = 0
        super().__init__(channel=channel)

    def send(self, msg, timeout=None):
        self._sends += 1
        if self._sends % 4 == 0:
            raise can.CanOperationError("transmit buffer full")
        self._bus.send(msg, timeout)

    def _recv_internal(self, timeout):
        self._recvs += 1
        if self._recvs % 5 == 0:
            raise can.CanOperationError("bus-off")
        return self._bus.recv(timeout), False

    def shutdown(self):
        self._bus.shutdown()
        super().shutdown()


def test_bus_errors_are_counted_and_a_silent_motor_ends_in_damping():
    channel = f"hwb_test_{next(_channels)}"
    emulator_bus = can.Bus(interface="virtual", channel=channel)
    emulator = MitMotorEmulator(emulator_bus, range(1, N))  # motor 12 (RL_calf) is missing
    stop = threading.Event()
    thread = threading.Thread(target=emulator.run, args=(stop,), daemon=True)
    thread.start()
    transport = MitCanTransport(one_bus_config(channel), bus_factory=FlakyBus)
    sup = Supervisor(SupervisorConfig(), SafetyLayer(SafetyConfig()))
    try:
        states = []
        for _ in range(30):
            transport.send(JointTargets.damping())
            time.sleep(0.002)
            states.append(transport.receive(time.monotonic()))
            out = sup.step(time.monotonic(), states[-1])
        assert transport.counters["send_errors"] > 0 and transport.counters["bus_errors"] > 0
        assert all(s is None for s in states)  # one motor never answers: no complete state
        assert out.mode is Mode.DAMPING and not sup.state_ok
    finally:
        stop.set()
        thread.join()
        transport.close()
        emulator_bus.shutdown()


def test_emulator_executable_serves_a_virtual_bus():
    channel = f"hwb_test_{next(_channels)}"
    runner = threading.Thread(target=emulator_main, args=(
        ["--interface", "virtual", "--channel", channel, "--ids", *map(str, range(1, N + 1)), "--duration", "0.6",
         "--reply-length", "8"],), daemon=True)
    runner.start()
    time.sleep(0.1)
    transport = MitCanTransport(one_bus_config(channel))
    try:
        state = cycle(transport, JointTargets.damping(), cycles=10)
        assert state is not None and np.all(state.temperature == 30.0)
    finally:
        transport.close()
        runner.join()


def test_bus_load_and_config_validation():
    # 3 motors x (130 + 110) bit x 500 Hz / 1 Mbit/s = 0.36 per bus
    assert bus_load(CanConfig(), 500.0) == pytest.approx([0.36] * 4)
    assert bus_load(one_bus_config("x"), 500.0) == pytest.approx([1.44])
    assert CanConfig().problems() == []
    for bad in (dict(motor_ids=(1,) * N), dict(joint_bus=(5,) * N), dict(direction=(0.5,) * N),
                dict(master_id=1), dict(channels=()), dict(p_min=20.0), dict(zero_offset=(0.0,))):
        assert CanConfig(**bad).problems(), bad
    with pytest.raises(ConfigError):
        MitCanTransport(CanConfig(motor_ids=(1,) * N))
    with pytest.raises(TransportOpenError):
        MitCanTransport(CanConfig(interface="no_such_interface"))
