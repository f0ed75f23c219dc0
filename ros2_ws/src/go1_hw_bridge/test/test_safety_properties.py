"""The torque invariant, proven over arbitrary states and commands (Hypothesis), on the wire of both transports.

For each example a robot (a socket crafting CRC-valid LowStates, or CAN motor replies) reports an arbitrary
state, a publisher sends an arbitrary command (NaN, inf, 1e30, negative gains, anything), and the real pipeline
runs at an arbitrary torque scale: transport receive -> plausibility gate (the loop's) -> supervisor (following
that command) -> safety layer -> transport send. What the robot side decodes from the wire must satisfy: no NaN,
q* in the safe range, kp/kd capped, |kd dq*| within the scaled torque limit, and, for a TRUE joint state drawn
anywhere within the plausible error of the state the robot *reported* (impaired_loco.safety: the robot may lie
about its velocity, and its state is a packet old), |kp (q* - q) + kd (dq* - dq) + tau| within that limit (and
the exact worst case over that error, too); damping (kp 0, kd <= DAMPING_KD, tau 0) when the reported state was
implausible. The largest |torque| / limit seen is printed at the end of the module (pytest -s).
"""

from __future__ import annotations

import itertools
import os
import socket
import time

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets
from impaired_loco.plausibility import StateGate
from impaired_loco.safety import Limits, limit_targets, worst_torque

from go1_hw_bridge import go1_protocol as p
from go1_hw_bridge.errors import TransientError
from go1_hw_bridge.mit_protocol import MitRanges, MitReply, pack_reply, unpack_command
from go1_hw_bridge.safety import SafetyConfig, SafetyLayer
from go1_hw_bridge.signals import RobotState
from go1_hw_bridge.supervisor import Mode, Supervisor, SupervisorConfig
from go1_hw_bridge.transport_can import CanConfig, MitCanTransport

N = spec.NUM_JOINTS
EXAMPLES = int(os.environ.get("SAFETY_EXAMPLES", "1500"))
SCALE = 0.3  # the commissioning torque scale (config/hw_bridge_real_go1.yaml)
# Every torque scale a user may configure, the commissioning one and full torque always among them
SCALES = st.one_of(st.sampled_from([SCALE, 1.0]), st.floats(0.01, 1.0))
TOLERANCE = 1e-6  # N m: float64 arithmetic of the check itself
WORST: dict[str, float] = {}
PLAUSIBLE: dict[str, int] = {}
SEEN: dict[str, int] = {}

WILD = st.one_of(
    st.floats(-50.0, 50.0), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1e30, -1e30, 1e6, 300.0, 20.0, -20.0]),
)


def arrays(elements, n: int = N):
    return st.lists(elements, min_size=n, max_size=n).map(lambda v: np.array(v, dtype=np.float64))


COMMANDS = st.builds(JointTargets, arrays(WILD), arrays(WILD), arrays(WILD), arrays(WILD), arrays(WILD))
def _spread(u: list[float], margin: float) -> np.ndarray:
    lo, hi = spec.POSITION_LOWER - margin, spec.POSITION_UPPER + margin
    return np.array([lo[i] + v * (hi[i] - lo[i]) if 0.0 <= v <= 1.0 else v for i, v in enumerate(u)])


# Half the states a robot can be in (inside the range plus the gate's margin, within the velocity limit), half
# anything: near the range, NaN, inf, 1e30, +1.5 rad on a calf.
_unit = st.lists(st.floats(0.0, 1.0), min_size=N, max_size=N)
POSITIONS = st.one_of(
    _unit.map(lambda u: _spread(u, 0.14)),
    st.lists(st.one_of(st.floats(0.0, 1.0), st.sampled_from([np.nan, np.inf, 1e30, 1.5, -5.0])),
             min_size=N, max_size=N).map(lambda u: _spread(u, 0.3)),
)
VELOCITIES = st.one_of(
    arrays(st.floats(-30.0, 30.0)),
    arrays(st.one_of(st.floats(-60.0, 60.0), st.sampled_from([np.nan, 1e30, 20.0, -20.0]))),
)


@pytest.fixture(scope="module", autouse=True)
def report():
    yield
    for name in sorted(SEEN):
        print(f"\n{name}: {SEEN[name]} examples, max |torque| / limit = {WORST.get(name, float('nan')):.6f}"
              f" over the {PLAUSIBLE.get(name, 0)} with a plausible state (the others: damping)")


# Where the true state lies within the plausible error of the reported one, per joint as a fraction of that
# error in [-1, 1]: anywhere, and its corners (where the largest torque is).
_fraction = st.one_of(st.floats(-1.0, 1.0), st.sampled_from([-1.0, 1.0, 0.0]))
TRUTH = st.tuples(arrays(_fraction), arrays(_fraction))


def check(path: str, sent: JointTargets, q: np.ndarray, dq: np.ndarray, plausible: bool, limits: Limits,
          kd_cap: float, truth: tuple[np.ndarray, np.ndarray], q_quantum: float = 1e-6) -> None:
    """`q`, `dq`: the state reported; `truth`: where the true one is within its plausible error (TRUTH).
    `q_quantum`: the wire's position resolution (float32; CAN: 16 bits over the MIT range, floored)."""
    fields = (sent.q, sent.dq, sent.kp, sent.kd, sent.tau)
    assert all(np.all(np.isfinite(v)) for v in fields), sent
    assert np.all(sent.q >= limits.position_lower - q_quantum) and np.all(sent.q <= limits.position_upper + q_quantum)
    assert np.all(sent.kp >= 0.0) and np.all(sent.kp <= limits.kp_max)
    assert np.all(sent.kd >= 0.0) and np.all(sent.kd <= kd_cap)
    assert np.all(np.abs(sent.kd * sent.dq) <= limits.torque_limit + TOLERANCE)  # what dq* adds on its own
    SEEN[path] = SEEN.get(path, 0) + 1
    if not plausible:
        assert np.all(sent.kp == 0.0) and np.all(sent.kd <= spec.DAMPING_KD) and np.all(np.abs(sent.tau) < 0.01)
        return
    PLAUSIBLE[path] = PLAUSIBLE.get(path, 0) + 1
    error_q, speed = limits.state_error(dq)
    q_true, dq_true = q + truth[0] * error_q, truth[1] * speed
    torque = np.abs(sent.torque(q_true, dq_true))
    assert np.all(torque <= limits.torque_limit + TOLERANCE), (torque, limits.torque_limit, q_true, dq_true)
    worst = worst_torque(sent, q, error_q, speed)
    assert np.all(worst <= limits.torque_limit + TOLERANCE), (worst, limits.torque_limit)
    WORST[path] = max(WORST.get(path, 0.0), float(np.max(worst / limits.torque_limit)))


# --- the core function, exact and with both wires ------------------------------------------------------------
@settings(max_examples=EXAMPLES * 2, deadline=None)
@given(COMMANDS, POSITIONS, VELOCITIES, SCALES, TRUTH)
def test_limit_targets_holds_the_invariant_for_any_command_and_state(command, q, dq, scale, truth):
    limits = Limits.of(scale)
    plausible = StateGate().check(0.0, q, dq) is None
    # What a bridge does with an implausible state: damping, under the static caps
    out = limit_targets(command, limits, q, dq) if plausible else limit_targets(JointTargets.damping(), limits)
    check("core", out, q, dq, plausible, limits, limits.kd_max, truth)


# --- the UDP path: a fake robot on loopback crafting CRC-valid LowStates -----------------------------------
class Robot:
    def __init__(self, robot_port: int, local_port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", robot_port))
        self.sock.settimeout(5.0)
        self.peer = ("127.0.0.1", local_port)

    def latest_command(self) -> p.MotorCommands:
        self.sock.settimeout(5.0)
        packet = self.sock.recv(2048)
        self.sock.settimeout(0.0)
        try:
            while True:
                packet = self.sock.recv(2048)
        except BlockingIOError:
            pass
        return p.decode_low_cmd(packet)


def low_state(q, dq, tick) -> p.LowStateFields:
    pad = lambda v, fill=0.0: np.concatenate([v, np.full(20 - N, fill)])  # noqa: E731
    return p.LowStateFields(
        motor_mode=np.full(20, p.MODE_SERVO, dtype=np.uint8), q=pad(q), dq=pad(dq), ddq=np.zeros(20),
        tau_est=np.zeros(20), temperature=np.full(20, 40, dtype=np.int8), quaternion=np.array([1.0, 0, 0, 0]),
        gyroscope=np.zeros(3), accelerometer=np.array([0.0, 0.0, 9.81]), rpy=np.zeros(3),
        foot_force=np.full(4, 30.0), foot_force_est=np.zeros(4), tick=tick,
    )


class Path:
    """One bridge pipeline as the loop runs it (receive, gate, supervisor, send), set up following a command."""

    def __init__(self, transport) -> None:
        self.transport = transport

    def follow(self, first: RobotState, now: float, scale: float) -> Supervisor:
        self.safety = SafetyLayer(SafetyConfig(torque_limit_scale=scale), wire=self.transport.wire_image)
        self.limits = self.safety.config.limits
        sup = Supervisor(SupervisorConfig(command_timeout=10.0, state_timeout=10.0), self.safety)
        sup.step(now, first)
        sup.submit_command(JointTargets.hold(first.q, spec.POLICY_KP, spec.POLICY_KD), now)
        assert sup.request("enable_commands", now)[0]
        return sup

    def cycle(self, sup: Supervisor, gate: StateGate, command: JointTargets, now: float) -> bool:
        """Returns whether the state received was plausible."""
        sup.submit_command(command, now)
        try:
            state = self.transport.receive(now)
        except TransientError:
            state = None
        finding = None if state is None else state.implausible(gate)
        if finding is not None and finding.damp:
            sup.trip("implausible_state_trips", finding.message)
        out = sup.step(now, state if finding is None else None)
        self.transport.send(out.targets)
        plausible = state is not None and finding is None
        assert plausible or out.mode is Mode.DAMPING or state is None
        return plausible


@pytest.fixture(scope="module")
def udp(tmp_path_factory):
    pytest.importorskip("unitree_legged_sdk.robot_interface")
    from go1_hw_bridge.transport_udp import SdkUdpTransport, UdpConfig

    from conftest import free_udp_port

    robot_port, local_port = free_udp_port(), free_udp_port()
    robot = Robot(robot_port, local_port)
    transport = SdkUdpTransport(UdpConfig(robot_ip="127.0.0.1", robot_port=robot_port, local_port=local_port))
    yield Path(transport), robot, itertools.count(1)
    transport.close()
    robot.sock.close()


def udp_receive(path: Path, robot: Robot, fields: p.LowStateFields, deadline: float = 5.0) -> RobotState | None:
    robot.sock.sendto(p.encode_low_state(fields), robot.peer)
    end = time.monotonic() + deadline
    while time.monotonic() < end:
        try:
            state = path.transport.receive(time.monotonic())
        except TransientError:
            return None
        if state is not None:
            return state
    raise AssertionError("the LowState never arrived")


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(command=COMMANDS, q=POSITIONS, dq=VELOCITIES, scale=SCALES, truth=TRUTH)
def test_udp_path_never_sends_beyond_the_limit(udp, command, q, dq, scale, truth):
    path, robot, ticks = udp
    first = udp_receive(path, robot, low_state(spec.DEFAULT_JOINT_POS, np.zeros(N), next(ticks)))
    now = time.monotonic()
    sup = path.follow(first, now, scale)
    reported = p.decode_low_state(p.encode_low_state(low_state(q, dq, next(ticks))))  # what the SDK will read
    robot.sock.sendto(p.encode_low_state(low_state(q, dq, reported.tick)), robot.peer)
    gate = StateGate()
    deadline = time.monotonic() + 5.0
    while True:  # wait until the packet is in: the cycle must see this state
        time.sleep(0.0002)
        plausible = path.cycle(sup, gate, command, time.monotonic())
        if plausible or sup.mode is Mode.DAMPING or time.monotonic() > deadline:
            break
    wire = robot.latest_command()
    sent = JointTargets(wire.q[:N], wire.dq[:N], wire.kp[:N], wire.kd[:N], wire.tau[:N])
    check("udp", sent, reported.q[:N], reported.dq[:N], plausible, path.limits, path.limits.kd_max, truth)


# --- the CAN path: 12 fake MIT motors replying with arbitrary values ---------------------------------------
_can_channels = itertools.count()


@pytest.fixture(scope="module")
def can_path():
    channel = f"hwb_prop_{next(_can_channels)}"
    config = CanConfig(interface="virtual", channels=(channel,), joint_bus=(0,) * N, motor_ids=tuple(range(1, N + 1)))
    transport = MitCanTransport(config)
    motors = can.Bus(interface="virtual", channel=channel)
    yield Path(transport), motors, config.ranges
    transport.close()
    motors.shutdown()


def reply_all(motors: can.BusABC, p_raw, v_raw, t_raw, temperature, error, ranges: MitRanges) -> None:
    for j in range(N):
        data = pack_reply(MitReply(j + 1, 0.0, 0.0, 0.0, float(temperature[j]), int(error[j])), ranges, length=8)
        data = bytes((data[0], p_raw[j] >> 8, p_raw[j] & 0xFF, v_raw[j] >> 4, ((v_raw[j] & 0xF) << 4) | (t_raw[j] >> 8),
                      t_raw[j] & 0xFF)) + data[6:]
        motors.send(can.Message(arbitration_id=0, data=data, is_extended_id=False))


def drain_commands(motors: can.BusABC, ranges: MitRanges) -> JointTargets:
    got = {}
    while (msg := motors.recv(timeout=0.0)) is not None:
        got[msg.arbitration_id] = unpack_command(bytes(msg.data), ranges)
    assert sorted(got) == list(range(1, N + 1))
    c = [got[j + 1] for j in range(N)]
    return JointTargets(*(np.array([getattr(m, f) for m in c]) for f in ("p", "v", "kp", "kd", "t")))


def u16(x):
    return st.one_of(st.integers(0, (1 << x) - 1), st.sampled_from([0, (1 << x) - 1, 1 << (x - 1)]))


def _raw_positions(u: list[float]) -> list[int]:
    r = MitRanges()
    return [int((float(v) - r.p_min) * 65535 / (r.p_max - r.p_min)) for v in _spread(u, 0.14)]


# Half the examples a motor set in a state it can be in (cool, no error, inside the range); half anything.
_sane = st.tuples(_unit.map(_raw_positions), st.lists(st.integers(1700, 2400), min_size=N, max_size=N),
                  st.lists(u16(12), min_size=N, max_size=N), st.just([40] * N), st.just([0] * N))
_wild = st.tuples(st.lists(u16(16), min_size=N, max_size=N), st.lists(u16(12), min_size=N, max_size=N),
                  st.lists(u16(12), min_size=N, max_size=N),
                  st.lists(st.sampled_from([30, 40, 84, 120, 200]), min_size=N, max_size=N),
                  st.lists(st.sampled_from([0, 0, 0, 0, 1, 2, 5]), min_size=N, max_size=N))


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(command=COMMANDS, motors_report=st.one_of(_sane, _wild), scale=SCALES, truth=TRUTH)
def test_can_path_never_sends_beyond_the_limit(can_path, command, motors_report, scale, truth):
    p_raw, v_raw, t_raw, temperature, error = motors_report
    path, motors, ranges = can_path
    home = lambda v: int((v - ranges.p_min) * 65535 / (ranges.p_max - ranges.p_min))  # noqa: E731
    mid12 = [2048] * N
    reply_all(motors, [home(v) for v in spec.DEFAULT_JOINT_POS], mid12, mid12, [30] * N, [0] * N, ranges)
    now = time.monotonic()
    first = path.transport.receive(now)
    assert first is not None
    sup = path.follow(first, now, scale)
    path.transport.send(JointTargets.damping())
    drain_commands(motors, ranges)
    reply_all(motors, p_raw, v_raw, t_raw, temperature, error, ranges)
    gate = StateGate()
    now = time.monotonic() + 0.01
    latest = path.transport._latest  # the reported values exactly as decoded
    plausible = path.cycle(sup, gate, command, now)
    reported = (latest.q.copy(), latest.dq.copy())
    sent = drain_commands(motors, ranges)
    check("can", sent, reported[0], reported[1], plausible, path.limits, min(path.limits.kd_max, ranges.kd_max),
          truth, q_quantum=(ranges.p_max - ranges.p_min) / 65535)
