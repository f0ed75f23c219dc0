"""Issue 25, "a robot that lies within the plausible range": the attacks one by one, through the bridge's pipeline
(plausibility gate -> supervisor -> safety layer -> the UDP wire), against what the joints really do (the
emulator's MuJoCo Go1, or a joint that stands still while the robot says otherwise). `pytest -s` prints the
figure of each."""

from __future__ import annotations

import numpy as np
import pytest

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets
from impaired_loco.plausibility import StateGate

from go1_hw_bridge import go1_protocol as p
from go1_hw_bridge.go1_emulator import Go1Board
from go1_hw_bridge.safety import SafetyConfig, SafetyLayer
from go1_hw_bridge.signals import RobotState
from go1_hw_bridge.supervisor import Mode, Supervisor, SupervisorConfig
from go1_hw_bridge.transport_udp import SdkUdpTransport

N = spec.NUM_JOINTS
WIRE = SdkUdpTransport.wire_image.__get__(object())  # the UDP rounding, no socket needed


def report(what: str, figure: str) -> None:
    print(f"\n[issue 25] {what}: {figure}")


class Pipeline:
    """The loop's cycle without sockets: gate, supervisor (following one publisher), safety layer, UDP wire."""

    def __init__(self, first: RobotState, scale: float) -> None:
        self.layer = SafetyLayer(SafetyConfig(torque_limit_scale=scale), wire=WIRE)
        self.limit = self.layer.config.torque_limit
        self.sup = Supervisor(SupervisorConfig(), self.layer)
        self.gate = StateGate()
        assert first.implausible(self.gate) is None
        self.sup.step(first.stamp, first)
        self.sup.submit_command(JointTargets.hold(first.q, spec.POLICY_KP, spec.POLICY_KD), first.stamp)
        assert self.sup.request("enable_commands", first.stamp)[0]

    def cycle(self, reported: RobotState, command: JointTargets | None) -> JointTargets:
        """What the motors decode for this cycle; `command` None: the publisher sends nothing."""
        if command is not None:
            self.sup.submit_command(command, reported.stamp)
        finding = reported.implausible(self.gate)
        if finding is not None and finding.damp:
            self.sup.trip("implausible_state_trips", finding.message)
        return WIRE(self.sup.step(reported.stamp, reported if finding is None else None).targets)


def still_state(t: float, dq: float, tau_est: float) -> RobotState:
    return RobotState(stamp=t, q=spec.DEFAULT_JOINT_POS.copy(), dq=np.full(N, dq), tau_est=np.full(N, tau_est),
                      quaternion=np.array([1.0, 0.0, 0.0, 0.0]), gyro=np.zeros(3), acc=np.array([0.0, 0.0, 9.81]))


@pytest.mark.parametrize("scale", [1.0, 0.3])
@pytest.mark.parametrize("command", ["policy", "damping", "none"])
def test_a_velocity_the_joints_do_not_have_is_never_turned_into_a_push(scale, command):
    # The robot reports dq = 25 rad/s and tauEst 127.99 N m on every joint while its joints stand still. Before:
    # dq* was moved to 20.3 rad/s so that kd (dq* - 25) fit the limit, and the still joints were asked 101 N m
    # (limit 23.7) for 126 LowCmds.
    pipe = Pipeline(still_state(0.0, 0.0, 0.0), scale)
    if command == "damping":
        pipe.sup.request("damp", 0.0)
    cmd = {"policy": JointTargets.hold(spec.DEFAULT_JOINT_POS + 0.05, spec.POLICY_KP, spec.POLICY_KD),
           "damping": None, "none": None}[command]
    worst, damped_at = 0.0, None
    for k in range(126):
        sent = pipe.cycle(still_state(0.002 * (k + 1), 25.0, 127.99), cmd)
        if damped_at is None and pipe.sup.mode is Mode.DAMPING and command == "policy":
            damped_at = k + 1
        truth = np.abs(sent.torque(spec.DEFAULT_JOINT_POS, np.zeros(N)))  # what the still joints get
        assert np.all(truth <= pipe.limit + 1e-9), (k, truth)
        assert np.all(np.abs(sent.kd * sent.dq) <= pipe.limit + 1e-9)
        worst = max(worst, float(np.max(truth / pipe.limit)))
    if command == "policy":  # and PowerProtect notices 12 x 128 N m x 25 rad/s (38 kW) in 6 cycles
        assert damped_at is not None and damped_at <= 25, damped_at
    report(f"dq 25 rad/s reported on still joints, {command}, scale {scale}",
           f"max |torque| / limit on the true state = {worst:.4f} (was 101 N m at 23.7)"
           + (f"; damping after {damped_at} LowCmds ({pipe.sup.last_event})" if damped_at else ""))


class Board:
    """The emulator's MuJoCo Go1 standing, stepped by hand: the bridge reads its state once per 2 ms packet and
    the motors apply each command over the next 2 ms, at the physics rate, on the joints as they really move."""

    def __init__(self) -> None:
        self.board = Go1Board(start="standing")
        self.t = 0.0
        self.worst = 0.0

    def state(self) -> RobotState:
        q, dq = self.board.joint_state()
        return RobotState(stamp=self.t, q=q, dq=dq, tau_est=self.board.tau.copy(),
                          quaternion=self.board.data.qpos[3:7].copy(), gyro=np.zeros(3),
                          acc=np.array([0.0, 0.0, 9.81]))

    def apply(self, sent: JointTargets, limit: np.ndarray) -> None:
        pad = lambda v: np.concatenate([v, np.zeros(p.NUM_MOTORS - N)])  # noqa: E731
        self.board.command = p.MotorCommands(q=pad(sent.q), dq=pad(sent.dq), tau=pad(sent.tau), kp=pad(sent.kp),
                                             kd=pad(sent.kd))
        for _ in range(round(spec.LOWLEVEL_DT / self.board.model.opt.timestep)):
            q, dq = self.board.joint_state()
            asked = np.abs(sent.torque(q, dq))  # before the board's own saturation
            self.worst = max(self.worst, float(np.max(asked / limit)))
            self.board.step()
        self.t += spec.LOWLEVEL_DT


def test_a_huge_velocity_command_stays_under_the_limit_on_the_moving_joints():
    # kd = 1e6, dq* = 1e6 from a ROS command: before, 2 LowCmds asked 43.5 N m of a 35.6 N m calf (bounded against
    # a state one packet old, dq* set so that kd (dq* - dq) filled the limit exactly).
    robot = Board()
    pipe = Pipeline(robot.state(), 1.0)
    wild = JointTargets(spec.DEFAULT_JOINT_POS.copy(), np.full(N, 1e6), np.full(N, spec.POLICY_KP), np.full(N, 1e6),
                        np.zeros(N))
    for _ in range(100):
        robot.apply(pipe.cycle(robot.state(), wild), pipe.limit)
    assert robot.worst <= 1.0, robot.worst
    report("kd 1e6, dq* 1e6 for 100 LowCmds on the emulator's joints", f"max |torque| / limit = {robot.worst:.4f} "
           "(was 43.5 / 35.6 = 1.22)")


def test_damping_after_wild_commands_is_bounded_under_the_commissioning_scale():
    # Torque scale 0.3 (7.1 N m on hips and thighs): tau = 1e6, then q* = +10 rad, then damping. Before: one
    # damping LowCmd carried kd 4.9 with dq* 16.7 rad/s, 82.6 N m on the joint as it really moved.
    robot = Board()
    pipe = Pipeline(robot.state(), 0.3)
    pushes = [JointTargets(spec.DEFAULT_JOINT_POS.copy(), np.zeros(N), np.zeros(N), np.zeros(N), np.full(N, 1e6)),
              JointTargets.hold(np.full(N, 10.0), spec.LOCK_KP, spec.POLICY_KD)]
    for cmd in pushes:
        for _ in range(50):
            robot.apply(pipe.cycle(robot.state(), cmd), pipe.limit)
    assert pipe.sup.request("damp", robot.t)[0]
    damped = []
    for _ in range(200):
        sent = pipe.cycle(robot.state(), None)
        robot.apply(sent, pipe.limit)
        damped.append(sent)
    assert pipe.sup.mode is Mode.DAMPING and all(np.all(s.kp == 0.0) and np.all(s.dq == 0.0) for s in damped)
    assert robot.worst <= 1.0, robot.worst
    report("tau 1e6, q* +10 rad, then damping at torque scale 0.3 on the emulator's joints",
           f"max |torque| / limit = {robot.worst:.4f}, damping dq* 0 (was 82.6 N m at 7.1)")


# --- the UDP path, a fake robot sending CRC-valid lies: the loop's cycle (receive, gate, publish, supervisor) ---
class UdpRig:
    """The official SDK binding against a socket playing the robot, under the loop's own cycle on a test clock:
    one LowState sent, one cycle run, 2 ms of robot time per packet."""

    def __init__(self, robot_port: int, local_port: int) -> None:
        pytest.importorskip("unitree_legged_sdk.robot_interface")
        import socket

        from go1_hw_bridge.loop import LoopConfig, LowLevelLoop
        from go1_hw_bridge.transport_udp import UdpConfig

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", robot_port))
        self.peer = ("127.0.0.1", local_port)
        self.transport = SdkUdpTransport(UdpConfig(robot_ip="127.0.0.1", robot_port=robot_port,
                                                   local_port=local_port))
        self.now = 0.0
        self.sup = Supervisor(SupervisorConfig(), SafetyLayer(SafetyConfig(), wire=self.transport.wire_image))
        self.published: list[RobotState] = []
        self.command: JointTargets | None = None  # what the policy sends every cycle once followed
        self.loop = LowLevelLoop(self.transport, self.sup, self.published.append, LoopConfig(),
                                 clock=lambda: self.now)

    def cycle(self, fields: p.LowStateFields) -> None:
        import time

        self.now += spec.LOWLEVEL_DT
        self.sock.sendto(p.encode_low_state(fields), self.peer)
        time.sleep(0.001)  # loopback delivery
        if self.command is not None:
            self.sup.submit_command(self.command, self.now)
        self.loop._cycle(self.now, on_deadline=True)

    def follow(self) -> None:
        self.command = JointTargets.hold(self.loop.last_state.q, spec.POLICY_KP, spec.POLICY_KD)
        self.sup.submit_command(self.command, self.now)
        assert self.sup.request("enable_commands", self.now)[0], self.sup.last_event

    def close(self) -> None:
        self.transport.close()
        self.sock.close()


@pytest.fixture
def rig(udp_ports):
    r = UdpRig(*udp_ports)
    yield r
    r.close()


def walking(k: int, moving: bool = True) -> p.LowStateFields:
    """The k-th LowState of a robot walking in place (ticks in ms, as the go1 branch's comm.h says)."""
    phase = 2.0 * np.pi * k * spec.LOWLEVEL_DT
    q, dq = np.zeros(20), np.zeros(20)
    amplitude = 0.2 if moving else 0.0
    q[:N] = spec.DEFAULT_JOINT_POS + amplitude * np.sin(phase)
    dq[:N] = amplitude * 2.0 * np.pi * np.cos(phase)  # up to 1.3 rad/s: above a resting robot's noise
    return p.LowStateFields(
        motor_mode=np.full(20, p.MODE_SERVO, dtype=np.uint8), q=q, dq=dq, ddq=np.zeros(20), tau_est=np.zeros(20),
        temperature=np.full(20, 35, dtype=np.int8), quaternion=np.array([1.0, 0, 0, 0]), gyroscope=np.zeros(3),
        accelerometer=np.array([0.0, 0.0, 9.81]), rpy=np.zeros(3), foot_force=np.full(4, 30.0),
        foot_force_est=np.zeros(4), tick=100_000 + 2 * k)


@pytest.mark.parametrize("moving", [True, False])
def test_a_replayed_stream_is_refused_and_damps_and_is_never_taken_for_a_restart(rig, moving):
    # Before: the stream recorded 2 s earlier, played back, was re-synced to as a restarted robot after 50 packets
    # and 13 replayed states were published on /joint_states as current.
    live = 1500  # 3 s
    for k in range(live):
        rig.cycle(walking(k, moving))
    rig.follow()
    last_live = rig.published[-1].tick
    n_live = len(rig.published)
    for k in range(live - 1000, live - 500):  # 1 s of the stream of 2 s before
        rig.cycle(walking(k, moving))
    assert len(rig.published) == n_live and rig.published[-1].tick == last_live  # nothing replayed published
    counters = rig.transport.counters
    assert counters["tick_resyncs"] == 0 and counters["replayed_state"] >= 490, dict(counters)
    events = [e for e in rig.sup.drain_events() if "replayed" in e]
    assert rig.sup.mode is Mode.DAMPING and len(events) == 1, events  # damped, with one line
    assert rig.sup.counters["replayed_state_trips"] == 1
    report(f"2 s old stream replayed for 1 s ({'walking' if moving else 'at rest'})",
           f"0 states published, {counters['replayed_state']} refused as replayed, damping: {events[0]}")


def test_a_replay_beside_the_live_stream_is_refused_and_the_live_one_followed(rig):
    for k in range(1500):
        rig.cycle(walking(k))
    rig.follow()
    for k in range(1500, 1750):
        rig.cycle(walking(k - 1000))  # the replay
        rig.cycle(walking(k))  # the robot
    ticks = [s.tick for s in rig.published[-250:]]
    assert ticks == [walking(k).tick for k in range(1500, 1750)]
    assert rig.sup.mode is Mode.COMMAND, rig.sup.last_event
    assert rig.transport.counters["tick_resyncs"] == 0


def test_a_restarted_board_is_still_re_synced_to(rig):
    for k in range(500):
        rig.cycle(walking(k, moving=False))
    for k in range(60):  # the board rebooted: ticks from near zero, the joints at rest
        fields = walking(k, moving=False)
        fields.tick = 40 + 2 * k
        rig.cycle(fields)
    assert rig.transport.counters["tick_resyncs"] == 1 and rig.published[-1].tick == 40 + 2 * 59


@pytest.mark.parametrize("sensor, value", [("gyroscope", np.inf), ("accelerometer", np.nan),
                                           ("accelerometer", 1e4)])
def test_a_non_finite_imu_is_not_published_and_damps(rig, sensor, value):
    # Before: gyroscope +inf or accelerometer NaN for 300 ms: 15 non-finite /imu/data published, no damping.
    for k in range(500):
        rig.cycle(walking(k))
    rig.follow()
    n_good = len(rig.published)
    for k in range(500, 650):  # 300 ms
        fields = walking(k)
        getattr(fields, sensor)[1] = value
        rig.cycle(fields)
    assert len(rig.published) == n_good
    assert all(np.all(np.isfinite(s.gyro)) and np.all(np.isfinite(s.acc)) for s in rig.published)
    events = [e for e in rig.sup.drain_events() if sensor in e]
    # damped, the same line at most twice: once more after the state watchdog's "no robot state" in between
    assert rig.sup.mode is Mode.DAMPING and 1 <= len(events) <= 2 and len(set(events)) == 1, events
    assert rig.loop.counters[f"invalid_{sensor}"] == 150
    report(f"IMU {sensor} {value} for 300 ms", f"0 published, damping: {rig.sup.last_event}")
