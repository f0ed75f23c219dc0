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
from impaired_loco.safety import motor_torque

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
    worst = 0.0
    for k in range(126):
        sent = pipe.cycle(still_state(0.002 * (k + 1), 25.0, 127.99), cmd)
        truth = np.abs(motor_torque(sent, spec.DEFAULT_JOINT_POS, np.zeros(N)))  # what the still joints get
        assert np.all(truth <= pipe.limit + 1e-9), (k, truth)
        assert np.all(np.abs(sent.kd * sent.dq) <= pipe.limit + 1e-9)
        worst = max(worst, float(np.max(truth / pipe.limit)))
    report(f"dq 25 rad/s reported on still joints, {command}, scale {scale}",
           f"max |torque| / limit on the true state = {worst:.4f} (was 101 N m at 23.7)")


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
            asked = np.abs(motor_torque(sent, q, dq))  # before the board's own saturation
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
