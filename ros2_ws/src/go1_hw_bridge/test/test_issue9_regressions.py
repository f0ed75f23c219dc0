"""The attacks of issue 9, one by one, through the bridge's pipeline (plausibility gate -> supervisor -> safety
layer with the UDP wire's rounding): what used to reach the motors, and what does now. `pytest -s` prints the
figure of each."""

from __future__ import annotations

import numpy as np
import pytest

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets
from impaired_loco.plausibility import StateGate

from go1_hw_bridge.safety import SafetyConfig, SafetyLayer
from go1_hw_bridge.signals import RobotState
from go1_hw_bridge.supervisor import Mode, Supervisor, SupervisorConfig
from go1_hw_bridge.transport_udp import SdkUdpTransport

N = spec.NUM_JOINTS
FL_CALF = spec.resolve_joint("FL_calf").index


def state(t: float, q=None, dq=None) -> RobotState:
    return RobotState(stamp=t, q=spec.DEFAULT_JOINT_POS.copy() if q is None else q,
                      dq=np.zeros(N) if dq is None else dq, tau_est=np.zeros(N),
                      quaternion=np.array([1.0, 0.0, 0.0, 0.0]))


class Pipeline:
    def __init__(self, scale: float = 1.0) -> None:
        wire = SdkUdpTransport.wire_image.__get__(object())  # the UDP rounding, no socket needed
        self.layer = SafetyLayer(SafetyConfig(torque_limit_scale=scale), wire=wire)
        self.sup = Supervisor(SupervisorConfig(), self.layer)
        self.gate = StateGate()
        self.t = 0.0
        first = state(0.0)
        assert first.implausible(self.gate) is None
        self.sup.step(0.0, first)
        self.command = JointTargets.hold(spec.DEFAULT_JOINT_POS, spec.POLICY_KP, spec.POLICY_KD)
        self.sup.submit_command(self.command, 0.0)
        assert self.sup.request("enable_commands", 0.0)[0]

    def cycle(self, reported: RobotState, command: JointTargets | None = None) -> JointTargets:
        self.t = reported.stamp
        self.sup.submit_command(command or self.command, self.t)
        finding = reported.implausible(self.gate)
        if finding is not None and finding.damp:
            self.sup.trip("implausible_state_trips", finding.message)
        return self.sup.step(self.t, reported if finding is None else None).targets


def report(what: str, figure: str) -> None:
    print(f"\n[issue 9] {what}: {figure}")


@pytest.mark.parametrize("value", [1.5, 1e30])
def test_impossible_calf_position_damps_instead_of_driving(value):
    pipe = Pipeline()
    q = spec.DEFAULT_JOINT_POS.copy()
    q[FL_CALF] = value
    sent = [pipe.cycle(state(0.002 * (k + 1), q)) for k in range(165)]
    assert pipe.sup.mode is Mode.DAMPING and all(np.all(s.kp == 0.0) for s in sent)
    assert all(spec.SAFE_POSITION_LOWER[FL_CALF] <= s.q[FL_CALF] <= spec.SAFE_POSITION_UPPER[FL_CALF] for s in sent)
    report(f"FL_calf reported at {value:g} rad for 165 cycles", f"damping from cycle 1, max kp sent "
           f"{max(float(s.kp.max()) for s in sent)}")


def test_one_packet_jump_damps():
    pipe = Pipeline()
    pipe.cycle(state(0.002))
    q = spec.DEFAULT_JOINT_POS.copy()
    thigh = spec.resolve_joint("FL_thigh").index
    q[thigh] += 2.0  # still inside the thigh's range: only the jump gives it away
    out = pipe.cycle(state(0.004, q))
    assert pipe.sup.mode is Mode.DAMPING and np.all(out.kp == 0.0) and "jumped" in pipe.sup.last_event
    report("+2 rad in one packet (inside the range)", "damping (position_jump); q* kept in range")


@pytest.mark.parametrize("scale", [1.0, 0.3])
def test_velocity_term_is_torque_limited(scale):
    pipe = Pipeline(scale)
    limit = spec.TORQUE_LIMIT * scale
    worst = 0.0
    for k, (kd, v) in enumerate([(10.0, 20.0), (10.0, -20.0), (0.5, 20.0), (0.5, -20.0)]):
        cmd = JointTargets(spec.DEFAULT_JOINT_POS.copy(), np.full(N, v), np.full(N, spec.POLICY_KP), np.full(N, kd),
                           np.zeros(N))
        reported = state(0.002 * (k + 1))
        out = pipe.cycle(reported, cmd)
        torque = np.abs(SdkUdpTransport.wire_image(None, out).torque(reported.q, reported.dq))
        assert np.all(torque <= limit + 1e-9)
        worst = max(worst, float(np.max(torque / limit)))
    report(f"kd 10 / 0.5 with dq* +-20 rad/s at torque scale {scale}", f"max |torque| / limit = {worst:.4f} "
           "(was 200 N m at a 23.7 N m limit)")
