"""Supervisor: start in damping, ramps, handover, watchdogs, e-stop latch, trips, faults. Time is passed in."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode
from impaired_loco.stop_ladder import CROUCH_JOINT_POS

from go1_hw_bridge.safety import SafetyConfig, SafetyLayer
from go1_hw_bridge.signals import JointTargets, RobotState
from go1_hw_bridge.supervisor import Mode, Supervisor, SupervisorConfig

N = spec.NUM_JOINTS
FL_CALF = spec.resolve_joint("FL_calf").index
RR_HIP = spec.resolve_joint("RR_hip").index


def robot(t: float, q=None, dq=None, tau_est=None, quat=(1.0, 0.0, 0.0, 0.0)) -> RobotState:
    return RobotState(
        stamp=t, q=spec.DEFAULT_JOINT_POS.copy() if q is None else np.asarray(q, dtype=float),
        dq=np.zeros(N) if dq is None else dq, tau_est=np.zeros(N) if tau_est is None else tau_est,
        quaternion=np.asarray(quat, dtype=float),
    )


def policy(q=None, kp=spec.POLICY_KP) -> JointTargets:
    q = spec.DEFAULT_JOINT_POS + 0.05 if q is None else q
    return JointTargets(np.asarray(q, float), np.zeros(N), np.full(N, kp), np.full(N, spec.POLICY_KD), np.zeros(N))


def is_damping(t: JointTargets) -> bool:
    return bool(np.all(t.kp == 0.0) and np.all(t.kd == spec.DAMPING_KD) and np.all(t.tau == 0.0))


@pytest.fixture
def sup() -> Supervisor:
    return Supervisor(SupervisorConfig(), SafetyLayer(SafetyConfig()))


def commanding(sup: Supervisor, t: float = 0.0) -> float:
    """Bring `sup` into COMMAND mode at time t; returns the time."""
    sup.step(t, robot(t))
    assert sup.submit_command(policy(), t) is None
    ok, msg = sup.request("enable_commands", t)
    assert ok, msg
    return t


def test_starts_in_damping_and_ignores_commands_until_enabled(sup):
    out = sup.step(0.0, None)
    assert out.mode is Mode.DAMPING and is_damping(out.targets)
    sup.submit_command(policy(), 0.0)
    out = sup.step(0.001, robot(0.001))
    assert out.mode is Mode.DAMPING and is_damping(out.targets) and out.command_seq is None


def test_requests_need_a_fresh_state(sup):
    ok, msg = sup.request("stand_up", 0.0)
    assert not ok and "robot state" in msg
    sup.step(0.0, robot(0.0))
    sup.step(0.2, None)  # 200 ms without a state
    assert not sup.request("stand_up", 0.2)[0]


def test_stand_up_ramps_from_the_measured_pose_then_holds(sup):
    lying = spec.LYING_JOINT_POS.copy()
    lying[2] = -2.80  # calf rests beyond the SDK limit: the ramp starts at the limit, no jump beyond it
    sup.step(0.0, robot(0.0, q=lying))
    ok, _ = sup.request("stand_up", 0.0)
    assert ok and sup.mode is Mode.STAND_UP
    start = np.clip(lying, spec.SAFE_POSITION_LOWER, spec.SAFE_POSITION_UPPER)
    out = sup.step(0.0, robot(0.0, q=lying))
    np.testing.assert_allclose(out.targets.q, start)
    np.testing.assert_allclose(out.targets.dq, 0.0)
    assert np.all(out.targets.kp == spec.STAND_KP) and np.all(out.targets.kd == spec.STAND_KD)
    mid = sup.step(1.0, robot(1.0, q=lying)).targets  # u = 0.5: smoothstep 0.5, peak velocity 1.5 delta / T
    # the torque limit may pull the target towards the measured joints; the raw ramp is halfway:
    raw_mid = start + 0.5 * (spec.DEFAULT_JOINT_POS - start)
    assert np.all(np.abs(mid.q - start) <= np.abs(raw_mid - start) + 1e-12)
    out = sup.step(2.0, robot(2.0))
    assert sup.mode is Mode.HOLD
    np.testing.assert_allclose(sup.step(2.5, robot(2.5)).targets.q, spec.DEFAULT_JOINT_POS)


def test_lie_down_ends_in_damping(sup):
    sup.step(0.0, robot(0.0))
    sup.request("stand_up", 0.0)
    sup.step(2.0, robot(2.0))
    assert sup.request("lie_down", 2.0)[0]
    out = sup.step(3.0, robot(3.0))
    assert out.mode is Mode.LIE_DOWN and not is_damping(out.targets)
    out = sup.step(4.0, robot(4.0))
    assert out.mode is Mode.DAMPING and is_damping(out.targets)


def test_enable_commands_refuses_a_jump_and_a_stale_command(sup):
    sup.step(0.0, robot(0.0))
    assert "no /joint_commands" in sup.request("enable_commands", 0.0)[1]
    sup.submit_command(policy(q=spec.DEFAULT_JOINT_POS + 0.5), 0.0)
    ok, msg = sup.request("enable_commands", 0.0)
    assert not ok and "jump" in msg
    sup.submit_command(policy(), 0.0)
    assert "no fresh" in sup.request("enable_commands", 0.5)[1]
    assert sup.request("enable_commands", 0.05)[0]


def test_enable_commands_from_hold_refuses_a_limp_command(sup):
    sup.step(0.0, robot(0.0))
    sup.request("stand_up", 0.0)
    sup.step(2.0, robot(2.0))
    assert sup.mode is Mode.HOLD
    sup.submit_command(JointTargets.damping(spec.DEFAULT_JOINT_POS), 2.0)
    ok, msg = sup.request("enable_commands", 2.0)
    assert not ok and "drop the robot" in msg
    sup.submit_command(policy(), 2.01)
    assert sup.request("enable_commands", 2.01)[0]


def test_command_mode_follows_commands_through_the_safety_layer(sup):
    commanding(sup)
    cmd = policy(q=spec.DEFAULT_JOINT_POS + 0.1)
    sup.submit_command(cmd, 0.01)
    out = sup.step(0.012, robot(0.012))
    assert out.mode is Mode.COMMAND and out.command_seq == 2 and out.command_time == 0.01
    np.testing.assert_allclose(out.targets.q, np.clip(cmd.q, spec.SAFE_POSITION_LOWER, spec.SAFE_POSITION_UPPER))


def test_a_late_command_is_held_as_a_stance_and_followed_again_when_it_returns(sup):
    commanding(sup)
    walking = JointTargets(spec.DEFAULT_JOINT_POS + 0.05, np.full(N, 2.0), np.full(N, spec.POLICY_KP),
                           np.full(N, spec.POLICY_KD), np.full(N, 1.5))
    assert sup.submit_command(walking, 0.002) is None
    # Cycles every 2 ms: the watchdog trips on the last cycle before 100 ms, so the hold is in force at 100 ms.
    assert sup.step(0.099, robot(0.099)).mode is Mode.COMMAND
    out = sup.step(0.1005, robot(0.1005))
    assert out.mode is Mode.COMMAND_LATE and out.command_seq is None
    np.testing.assert_allclose(out.targets.q, walking.q)  # the last pose, with its gains ...
    assert np.all(out.targets.kp == spec.POLICY_KP) and np.all(out.targets.kd == spec.POLICY_KD)
    assert np.all(out.targets.dq == 0.0) and np.all(out.targets.tau == 0.0)  # ... but neither swinging nor pushing
    assert sup.counters["command_timeouts"] == 1 and "no /joint_commands for 98 ms: holding" in sup.last_event
    # The longest stall measured (134 ms at normal priority, benchmarks/stall.json: a 154 ms gap after a 20 ms
    # period) comes back inside the hold: followed again. The 50 ms hold before it stopped the robot.
    assert sup.step(0.1545, robot(0.1545)).mode is Mode.COMMAND_LATE
    assert sup.submit_command(policy(), 0.156) is None
    out = sup.step(0.1565, robot(0.1565))
    assert out.mode is Mode.COMMAND and out.command_seq == sup.command_seq
    assert sup.counters["late_commands_resumed"] == 1 and "back after 154 ms" in sup.last_event


def test_a_dead_policy_crouches_the_robot_to_a_stop_then_lies_down_and_damps_in_bounded_time(sup):
    commanding(sup)
    ladder = sup.ladder_config()
    modes, events, t = [], [], 0.0
    while t < 10.0:
        t = round(t + 0.002, 6)
        out = sup.step(t, robot(t))
        if not modes or modes[-1][1] is not out.mode:
            modes.append((t, out.mode, out.targets))
            events.append(sup.last_event)
    assert [m for _, m, _ in modes] == [Mode.COMMAND, Mode.COMMAND_LATE, Mode.STOPPING, Mode.LIE_DOWN, Mode.DAMPING]
    (_, _, _), (t_late, _, _), (t_stop, _, _), (t_lie, _, lying), (t_damp, _, damp) = modes
    assert t_late <= 0.1
    assert t_stop == pytest.approx(t_late + ladder.hold_timeout, abs=0.002)
    assert t_lie == pytest.approx(t_stop + ladder.stop_duration + ladder.settle_duration, abs=0.002)
    assert t_damp <= 0.1 + ladder.to_damping() + 3 * 0.002  # bounded in time: each rung ends on a cycle
    assert is_damping(damp) and np.all(lying.kp == spec.STAND_KP)
    assert len(set(events)) == len(events) == 5 and sup.counters["command_timeouts"] == 1  # one line per rung
    assert "crouching to a stop" in events[2] and "lying down" in events[3] and "damping" in events[4]
    assert sup.submit_command(policy(), t) is None  # the publisher comes back: still damping until asked
    assert is_damping(sup.step(t + 0.002, robot(t + 0.002)).targets)


def test_the_stop_crouches_from_where_the_joints_are(sup):
    commanding(sup)
    bent = spec.DEFAULT_JOINT_POS + 0.2  # a leg mid-swing when the policy died
    t, out = 0.0, None
    while out is None or out.mode is not Mode.STOPPING:
        t = round(t + 0.002, 6)
        out = sup.step(t, robot(t, q=bent))
    np.testing.assert_allclose(out.targets.q, bent, atol=1e-3)  # no jump at the start of the stop
    end, q = t + sup.config.stop_duration, bent
    while t < end + 0.01:  # the joints follow (the safety layer keeps each target within reach of the joint)
        t = round(t + 0.002, 6)
        out = sup.step(t, robot(t, q=q))
        q = out.targets.q
    assert out.mode is Mode.STOPPING
    np.testing.assert_allclose(out.targets.q, CROUCH_JOINT_POS)
    assert np.all(out.targets.kp == spec.STAND_KP) and np.all(out.targets.dq == 0.0)


def test_a_returning_command_that_would_jump_is_not_followed(sup):
    commanding(sup)
    sup.step(0.1005, robot(0.1005))
    assert sup.mode is Mode.COMMAND_LATE
    for k in range(5):  # inside the hold (50 ms)
        sup.submit_command(policy(q=spec.DEFAULT_JOINT_POS + 0.5), 0.11 + 0.005 * k)
        out = sup.step(0.1105 + 0.005 * k, robot(0.1105 + 0.005 * k))
        assert out.mode is Mode.COMMAND_LATE and out.command_seq is None
    assert sup.counters["late_commands_refused"] == 1 and "not followed" in sup.last_event  # said once


def test_state_watchdog_damps_in_any_mode(sup):
    commanding(sup)
    sup.submit_command(policy(), 0.045)
    assert sup.step(0.047, None).mode is Mode.COMMAND  # state 47 ms old
    out = sup.step(0.0485, None)  # one more 2 ms cycle would pass state_timeout (50 ms)
    assert out.mode is Mode.DAMPING and is_damping(out.targets)
    assert sup.counters["state_timeouts"] == 1 and not sup.state_ok
    sup.step(0.07, robot(0.07))
    assert sup.state_ok and sup.mode is Mode.DAMPING


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_command_is_rejected_and_damps(sup, bad):
    commanding(sup)
    cmd = policy()
    cmd.q[FL_CALF] = bad
    problem = sup.submit_command(cmd, 0.01)
    assert problem is not None and "FL_calf" in problem[1]
    out = sup.step(0.012, robot(0.012))
    assert out.mode is Mode.DAMPING and is_damping(out.targets) and np.all(np.isfinite(out.targets.q))
    assert sup.counters["invalid_commands"] == 1


def test_negative_gain_is_rejected(sup):
    cmd = policy()
    cmd.kd[0] = -1.0
    assert "negative" in sup.submit_command(cmd, 0.0)[1]


def test_estop_latches_until_reset(sup):
    commanding(sup)
    ok, msg = sup.request("estop", 0.01)
    assert ok and is_damping(sup.step(0.011, robot(0.011)).targets)
    sup.submit_command(policy(), 0.012)
    for name in ("stand_up", "enable_commands"):
        ok, msg = sup.request(name, 0.012)
        assert not ok and "estop_reset" in msg
    assert sup.request("estop_reset", 0.02)[0]
    assert sup.mode is Mode.DAMPING and is_damping(sup.step(0.021, robot(0.021)).targets)
    assert sup.request("stand_up", 0.03)[0]
    assert sup.counters["estops"] == 1


def test_power_trip_damps_and_is_counted_once():
    sup = Supervisor(SupervisorConfig(), SafetyLayer(SafetyConfig(power_protect_factor=1)))
    commanding(sup)
    hot = dict(dq=np.full(N, 2.0), tau_est=np.full(N, 10.0))  # 240 W
    modes = []
    for k in range(10):
        t = 0.002 * (k + 1)
        sup.submit_command(policy(), t)
        modes.append(sup.step(t, robot(t, **hot)).mode)
    assert modes[:5] == [Mode.COMMAND] * 5 and modes[5:] == [Mode.DAMPING] * 5
    assert sup.counters["power_protect_trips"] == 1 and "power protection" in sup.last_event


def test_tilt_trip_damps_and_blocks_standing(sup):
    sup.step(0.0, robot(0.0))
    sup.request("stand_up", 0.0)
    fallen = (math.cos(0.6), math.sin(0.6), 0.0, 0.0)  # 69 deg roll
    assert sup.step(0.01, robot(0.01, quat=fallen)).mode is Mode.DAMPING
    assert sup.counters["tilt_trips"] == 1
    ok, msg = sup.request("stand_up", 0.02)
    assert not ok and "tilted" in msg


def test_faults_act_on_active_sources_and_zero_torque_also_on_damping(sup):
    mode = np.zeros(N, dtype=np.uint8)
    mode[FL_CALF], mode[RR_HIP] = FaultMode.ZERO_TORQUE, FaultMode.LOCKED
    lock = np.full(N, np.nan)
    lock[RR_HIP] = -0.2
    assert sup.set_faults(mode, lock, np.zeros(N), np.zeros(N), 0.0) is None
    damp = sup.step(0.0, robot(0.0)).targets
    # One zero-torque semantic (impaired_loco.faults): no kd on FL_calf even in damping; no stiff lock there
    assert damp.kp[FL_CALF] == 0.0 and damp.kd[FL_CALF] == 0.0 and damp.tau[FL_CALF] == 0.0
    others = np.setdiff1d(np.arange(N), [FL_CALF])
    assert np.all(damp.kp == 0.0) and np.all(damp.kd[others] == spec.DAMPING_KD)
    sup.request("stand_up", 0.0)
    sup.step(2.0, robot(2.0))
    hold = sup.step(2.1, robot(2.1)).targets
    assert hold.kp[FL_CALF] == 0.0 and hold.kd[FL_CALF] == 0.0
    assert hold.kp[RR_HIP] == spec.LOCK_KP and hold.kd[RR_HIP] == spec.LOCK_KD
    # the lock target is reached through the torque limit: kp 300 may ask at most TORQUE_LIMIT
    s = robot(2.1)
    assert abs(spec.LOCK_KP * (hold.q[RR_HIP] - s.q[RR_HIP])) <= spec.TORQUE_LIMIT[RR_HIP] + 1e-9
    others = np.setdiff1d(np.arange(N), [FL_CALF, RR_HIP])
    assert np.all(hold.kp[others] == spec.STAND_KP)


def test_timed_fault_expires(sup):
    mode = np.zeros(N, dtype=np.uint8)
    mode[FL_CALF] = FaultMode.ZERO_TORQUE
    duration, elapsed = np.zeros(N), np.zeros(N)
    duration[FL_CALF], elapsed[FL_CALF] = 1.0, 0.25  # published 0.25 s after its onset
    sup.set_faults(mode, np.full(N, np.nan), duration, elapsed, 10.0)
    sup.step(10.0, robot(10.0))
    sup.request("stand_up", 10.0)
    sup.step(12.0, robot(12.0))
    assert "FL_calf" in sup.status(10.7)["faults"]
    assert sup.status(10.76)["faults"] == "none"
    assert sup.step(12.1, robot(12.1)).targets.kp[FL_CALF] == spec.STAND_KP


def test_invalid_faults_are_rejected_and_damp(sup):
    sup.step(0.0, robot(0.0))
    sup.request("stand_up", 0.0)
    bad = np.zeros(N, dtype=np.uint8)
    bad[0] = 7
    assert sup.set_faults(bad, np.full(N, np.nan), np.zeros(N), np.zeros(N), 0.1) is not None
    assert sup.mode is Mode.DAMPING and sup.counters["invalid_faults"] == 1
    locked = np.zeros(N, dtype=np.uint8)
    locked[0] = FaultMode.LOCKED
    assert "lock position" in sup.set_faults(locked, np.full(N, np.nan), np.zeros(N), np.zeros(N), 0.1)
    assert "durations" in sup.set_faults(np.zeros(N, np.uint8), np.full(N, np.nan), np.full(N, -1.0), np.zeros(N), 0.1)


def test_unknown_request_status_and_events(sup):
    assert not sup.request("jump", 0.0)[0]
    status = sup.status(0.0)
    assert status["mode"] == "damping" and status["estop"] is False and status["faults"] == "none"
    sup.request("damp", 0.0)
    assert sup.drain_events() == ["damping requested"]
    assert sup.drain_events() == []


POLICY, ROGUE = b"policy-gid", b"rogue-gid"


def test_one_command_source_rogue_refused_and_counted(sup):
    sup.step(0.0, robot(0.0))
    assert sup.submit_command(policy(), 0.0, source=POLICY) is None
    ok, msg = sup.request("enable_commands", 0.0)
    assert ok and POLICY.hex()[:16] in msg
    rogue = policy(q=spec.DEFAULT_JOINT_POS - 0.05)
    for k in range(82):  # a second publisher joining at the same rate
        t = 0.001 * (k + 1)
        assert sup.submit_command(policy(), t, source=POLICY) is None
        kind, why = sup.submit_command(rogue, t, source=ROGUE)
        assert kind == "foreign_commands"
        out = sup.step(t, robot(t))
        np.testing.assert_allclose(out.targets.q, policy().q)  # never flips to the rogue's target
    assert sup.counters["foreign_commands"] == 82
    assert sup.status(0.1)["command_source"] == POLICY.hex()[:16]
    # A rogue's garbage is refused without dropping the robot
    nan = policy()
    nan.q[0] = np.nan
    assert sup.submit_command(nan, 0.1, source=ROGUE)[0] == "foreign_commands"
    assert sup.mode is Mode.COMMAND


def test_enable_refuses_two_active_publishers_and_handover_switches(sup):
    sup.step(0.0, robot(0.0))
    sup.submit_command(policy(), 0.0, source=POLICY)
    sup.submit_command(policy(), 0.0, source=ROGUE)
    ok, msg = sup.request("enable_commands", 0.0)
    assert not ok and "2 publishers" in msg
    sup.submit_command(policy(), 0.2, source=POLICY)  # the other went quiet
    sup.step(0.2, robot(0.2))
    assert sup.request("enable_commands", 0.2)[0]
    ok, msg = sup.request("handover", 0.2)
    assert not ok and "no other publisher" in msg
    new = b"new-policy"
    sup.submit_command(policy(q=spec.DEFAULT_JOINT_POS + 0.06), 0.21, source=new)
    assert sup.submit_command(policy(), 0.21, source=POLICY) is None
    ok, msg = sup.request("handover", 0.21)
    assert ok and new.hex()[:16] in msg and "handover" in sup.last_event
    out = sup.step(0.215, robot(0.215))
    np.testing.assert_allclose(out.targets.q, spec.DEFAULT_JOINT_POS + 0.06)
    assert sup.submit_command(policy(), 0.216, source=POLICY)[0] == "foreign_commands"


def test_stale_and_future_stamps_are_refused(sup):
    t = commanding(sup)
    kind, why = sup.submit_command(policy(), t, stamp_age=1.7e9)  # stamped 1970: a replayed bag
    assert kind == "stale_commands" and "ago" in why
    kind, why = sup.submit_command(policy(), t, stamp_age=-1.0)
    assert kind == "future_commands" and "future" in why
    assert sup.mode is Mode.COMMAND  # refused, not followed; the watchdog damps if nothing fresh comes
    sup.step(0.11, robot(0.11))
    assert sup.mode is Mode.COMMAND_LATE and sup.counters["command_timeouts"] == 1


def test_trip_damps_until_an_operator_request(sup):
    t = commanding(sup)
    sup.trip("implausible_state_trips", "robot state refused: FL_calf reported at 1.5 rad")
    for k in range(1, 50):  # fresh state and commands do not bring it back
        sup.submit_command(policy(), t + 0.002 * k)
        out = sup.step(t + 0.002 * k, robot(t + 0.002 * k))
        assert out.mode is Mode.DAMPING and np.all(out.targets.kp == 0.0)
    assert sup.counters["implausible_state_trips"] == 1
    assert sup.request("enable_commands", t + 0.1)[0]
