"""Unit tests of the policy node's core (controller.py), without ROS."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from impaired_loco import robot_spec as spec
from impaired_loco.observation import action_to_target
from impaired_loco.policy_bundle import PolicyBundle, PolicyOutput
from impaired_loco.train.export import export_random_bundle
from impaired_loco_controller.controller import (
    CommandStatus,
    Controller,
    ControllerConfig,
    Mode,
    Reading,
    Sensors,
    StandUpRamp,
    VelocityCommandFilter,
    imu_reading,
    low_state_sensors,
    REQUESTS,
)

PACKAGE = Path(__file__).resolve().parent.parent
RANGES = np.array([[-1.0, 1.5], [-0.3, 0.3], [-0.5, 0.5]])
UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])  # wxyz
STANDING_FORCE = np.full(4, 30.0)
DT = spec.CONTROL_DT


class FixedActor:
    """Returns one known action, so the walk command can be checked against action_to_target by hand."""

    def __init__(self, action: np.ndarray, has_estimator: bool = True) -> None:
        self.action = action
        self.kp = np.full(spec.NUM_JOINTS, spec.POLICY_KP)
        self.kd = np.full(spec.NUM_JOINTS, spec.POLICY_KD)
        self.command_ranges = RANGES
        self.has_estimator = has_estimator
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    def act(self, obs: np.ndarray, history: np.ndarray) -> PolicyOutput:
        self.calls.append((obs.copy(), history.copy()))
        prob = np.zeros(13)
        prob[0] = 1.0
        return PolicyOutput(action=self.action.copy(), latent=np.zeros(8), status_prob=prob)


def sensors(t: float, q: np.ndarray | None = None, quat: np.ndarray = UPRIGHT, imu_t: float | None = None,
            feet_t: float | None = None) -> Sensors:
    """All inputs received at `t` (or at imu_t / feet_t), robot at pose q."""
    q = spec.LYING_JOINT_POS if q is None else q
    return Sensors(
        joints=Reading((np.asarray(q, dtype=float), np.zeros(12)), t),
        imu=Reading((quat, np.zeros(3)), t if imu_t is None else imu_t),
        feet=Reading((STANDING_FORCE,), t if feet_t is None else feet_t),
    )


def make(actor=None, **overrides) -> Controller:
    return Controller(actor or FixedActor(np.zeros(12)), ControllerConfig(**overrides))


def stand_up(ctl: Controller, t0: float = 0.0) -> float:
    """Request stand and run the ramp to its end; returns the time after it."""
    ok, msg = ctl.request("stand", sensors(t0), t0)
    assert ok, msg
    t = t0
    while t <= t0 + ctl.config.stand_duration + DT:
        ctl.step(sensors(t, q=spec.DEFAULT_JOINT_POS), t)
        t += DT
    assert ctl.standing(t)
    return t


def walking(ctl: Controller) -> float:
    t = stand_up(ctl)
    ok, msg = ctl.request("walk", sensors(t), t)
    assert ok, msg
    return t


# --- parameters -------------------------------------------------------------------------------------------
def test_yaml_defaults_equal_the_declared_defaults():
    data = yaml.safe_load((PACKAGE / "config" / "policy_node.yaml").read_text())
    assert data["policy_node"]["ros__parameters"] == dataclasses.asdict(ControllerConfig())


def test_config_problems_name_the_bad_value():
    assert ControllerConfig().problems() == []
    problems = ControllerConfig(cmd_vel_timeout=-1.0, state_timeout=0.2, stand_duration=math.nan).problems()
    assert any("cmd_vel_timeout" in p for p in problems)
    assert any("state_timeout must be <= 0.1" in p for p in problems)
    assert any("stand_duration" in p for p in problems)
    assert ControllerConfig(inference_backend="tensorrt").problems() == [
        "inference_backend must be one of torchscript, onnxruntime, got 'tensorrt'"]


# --- stand-up ramp ----------------------------------------------------------------------------------------
def test_stand_up_ramp_is_monotonic_and_ends_at_the_default_pose():
    ramp = StandUpRamp(start=spec.LYING_JOINT_POS.copy(), duration=2.0)
    times = np.linspace(0.0, 2.5, 251)
    targets = np.array([ramp.target(t) for t in times])
    np.testing.assert_allclose(targets[0], spec.LYING_JOINT_POS)
    np.testing.assert_allclose(ramp.target(2.0), spec.DEFAULT_JOINT_POS, atol=1e-12)
    np.testing.assert_allclose(targets[-1], spec.DEFAULT_JOINT_POS, atol=1e-12)
    direction = np.sign(spec.DEFAULT_JOINT_POS - spec.LYING_JOINT_POS)
    steps = np.diff(targets, axis=0) * direction
    assert np.all(steps >= -1e-12), "a joint moved backwards during the ramp"
    assert not ramp.done(1.99) and ramp.done(2.0)


def test_stand_command_ramps_from_the_measured_pose_with_stand_gains():
    ctl = make(stand_duration=1.0)
    start = spec.LYING_JOINT_POS + 0.05
    ok, _ = ctl.request("stand", sensors(0.0, q=start), 0.0)
    assert ok
    first = ctl.step(sensors(0.0, q=start), 0.0).command
    np.testing.assert_allclose(first.q, start)
    np.testing.assert_allclose(first.kp, spec.STAND_KP)
    np.testing.assert_allclose(first.kd, spec.STAND_KD)
    np.testing.assert_allclose(first.tau, 0.0)
    held = ctl.step(sensors(1.5, q=spec.DEFAULT_JOINT_POS), 1.5).command
    np.testing.assert_allclose(held.q, spec.DEFAULT_JOINT_POS)


# --- velocity command -------------------------------------------------------------------------------------
def test_command_is_clamped_to_the_bundle_ranges():
    f = VelocityCommandFilter(RANGES, timeout=0.5)
    assert f.update(np.array([3.0, -1.0, 0.2]), 0.0) is CommandStatus.CLAMPED
    np.testing.assert_allclose(f.current(0.1), [1.5, -0.3, 0.2])
    assert f.update(np.array([1.0, 0.0, 0.0]), 0.2) is CommandStatus.ACCEPTED
    np.testing.assert_allclose(f.current(0.3), [1.0, 0.0, 0.0])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_command_is_rejected_and_treated_as_zero(bad):
    f = VelocityCommandFilter(RANGES, timeout=0.5)
    f.update(np.array([1.0, 0.0, 0.0]), 0.0)
    assert f.update(np.array([bad, 0.0, 0.0]), 0.1) is CommandStatus.REJECTED
    np.testing.assert_array_equal(f.current(0.2), np.zeros(3))


def test_stale_or_missing_command_is_zero():
    f = VelocityCommandFilter(RANGES, timeout=0.5)
    np.testing.assert_array_equal(f.current(0.0), np.zeros(3))
    f.update(np.array([1.0, 0.1, 0.2]), 1.0)
    np.testing.assert_allclose(f.current(1.5), [1.0, 0.1, 0.2])
    np.testing.assert_array_equal(f.current(1.51), np.zeros(3))


def test_walk_uses_the_filtered_command_in_the_observation():
    actor = FixedActor(np.zeros(12))
    ctl = make(actor)
    t = walking(ctl)
    # Clamped to the range, reached at the slew rate (1.5 m/s at 1 m/s^2: 75 steps).
    for _ in range(80):
        ctl.commands.update(np.array([5.0, 0.0, 0.0]), t)
        ctl.step(sensors(t, q=spec.DEFAULT_JOINT_POS), t)
        t += DT
    obs = actor.calls[-1][0]
    from impaired_loco.observation import COMMAND_SCALE, layout

    command = next(e for e in layout() if e["name"] == "command")
    np.testing.assert_allclose(obs[command["start"]:command["start"] + 3], np.array([1.5, 0.0, 0.0]) * COMMAND_SCALE)


# --- message parsing --------------------------------------------------------------------------------------
def low_state(previous=Sensors(), stamp=1.0, q=None, imu_valid=True, quat_xyzw=(0.0, 0.0, 0.0, 1.0),
              feet_valid=True, force=STANDING_FORCE) -> Sensors:
    q = np.arange(12) * 0.1 if q is None else q
    return low_state_sensors(previous, stamp, q, -q, imu_valid, np.array(quat_xyzw), np.array([0.1, 0.2, 0.3]),
                             feet_valid, np.asarray(force))


def test_low_state_gives_all_three_readings_with_one_stamp():
    s = low_state()
    np.testing.assert_allclose(s.joints.value[0], np.arange(12) * 0.1)
    np.testing.assert_allclose(s.joints.value[1], -np.arange(12) * 0.1)
    np.testing.assert_allclose(s.imu.value[0], UPRIGHT)  # x, y, z, w in -> w, x, y, z
    np.testing.assert_allclose(s.feet.value[0], STANDING_FORCE)
    assert s.joints.stamp == s.imu.stamp == s.feet.stamp == 1.0 and s.implausible() is None


def test_low_state_without_imu_or_feet_keeps_the_previous_reading_ageing():
    first = low_state(stamp=1.0)
    later = low_state(first, stamp=2.0, imu_valid=False, feet_valid=False)
    assert later.joints.stamp == 2.0 and later.imu.stamp == 1.0 and later.feet.stamp == 1.0


@pytest.mark.parametrize("bad, why", [
    (dict(q=np.full(12, math.nan)), "non-finite"),
    (dict(q=np.zeros(11)), "positions"),
    (dict(quat_xyzw=(0.0, 0.0, 0.0, 0.0)), "unit quaternion"),
    (dict(force=[1.0, 2.0, math.inf, 0.0]), "foot force"),
])
def test_implausible_low_state_changes_no_reading_and_is_recorded(bad, why):
    good = low_state(stamp=1.0)
    after = low_state(good, stamp=1.5, **bad)
    assert after.joints is good.joints and after.imu is good.imu and after.feet is good.feet
    assert why in after.implausible()
    assert low_state(after, stamp=1.6).implausible() is None  # a valid state ends it


def test_imu_quaternion_is_converted_to_wxyz_and_checked():
    quat, gyro = imu_reading((0.0, 0.0, 0.0, 2.0), (0.1, 0.2, 0.3))
    np.testing.assert_allclose(quat, [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(gyro, [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="unit quaternion"):
        imu_reading((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="non-finite"):
        imu_reading((0.0, 0.0, 0.0, 1.0), (math.nan, 0.0, 0.0))


# --- state machine ----------------------------------------------------------------------------------------
def test_starts_passive_without_torque():
    result = make().step(Sensors(), 0.0)
    assert result.mode is Mode.PASSIVE
    for gains in (result.command.kp, result.command.kd, result.command.tau):
        np.testing.assert_array_equal(gains, 0.0)


def test_walk_before_standing_is_refused():
    ctl = make()
    ok, msg = ctl.request("walk", sensors(0.0), 0.0)
    assert not ok and "~/stand" in msg and ctl.mode is Mode.PASSIVE
    ctl.request("stand", sensors(0.0), 0.0)
    ok, msg = ctl.request("walk", sensors(0.5), 0.5)  # ramp not finished yet
    assert not ok and ctl.mode is Mode.STAND_UP


def test_stand_without_joint_state_is_refused():
    ctl = make()
    ok, msg = ctl.request("stand", Sensors(), 0.0)
    assert not ok and "no joint state" in msg
    ok, msg = ctl.request("stand", sensors(0.0), 0.2)  # 200 ms old
    assert not ok and "200 ms old" in msg
    assert ctl.mode is Mode.PASSIVE


def test_passive_from_walk_is_refused_but_damping_then_passive_works():
    ctl = make()
    t = walking(ctl)
    ok, msg = ctl.request("passive", sensors(t), t)
    assert not ok and "~/damp" in msg and ctl.mode is Mode.WALK
    assert ctl.request("damp", sensors(t), t)[0] and ctl.mode is Mode.DAMPING
    assert ctl.request("passive", sensors(t), t)[0] and ctl.mode is Mode.PASSIVE


def test_unknown_request_is_refused():
    ok, msg = make().request("dance", sensors(0.0), 0.0)
    assert not ok and all(name in msg for name in REQUESTS)


def test_walk_command_is_the_policy_target_with_bundle_gains():
    action = np.linspace(-1.0, 1.0, 12)
    actor = FixedActor(action)
    ctl = make(actor)
    t = walking(ctl)
    result = ctl.step(sensors(t), t)
    assert result.mode is Mode.WALK
    np.testing.assert_allclose(result.command.q, action_to_target(action))
    np.testing.assert_allclose(result.command.kp, actor.kp)
    np.testing.assert_allclose(result.command.kd, actor.kd)
    np.testing.assert_array_equal(result.command.dq, 0.0)
    np.testing.assert_array_equal(result.command.tau, 0.0)
    assert result.inference_time is not None and result.inference_time >= 0.0


def test_entering_walk_resets_the_observation_history():
    actor = FixedActor(np.full(12, 0.5))
    ctl = make(actor)
    t = walking(ctl)
    for _ in range(10):
        ctl.step(sensors(t), t)
        t += DT
    ctl.request("damp", sensors(t), t)
    t = stand_up(ctl, t)
    ctl.request("walk", sensors(t), t)
    ctl.step(sensors(t), t)
    obs, history = actor.calls[-1]
    np.testing.assert_array_equal(obs[-24:], 0.0)  # last and previous action forgotten
    np.testing.assert_array_equal(history, np.broadcast_to(obs, history.shape))  # a fresh history


# --- the ladder: hold on a short gap, damp on a long one or a real fault ------------------------------------
def test_short_state_gap_in_walk_holds_the_last_command_and_says_so():
    ctl = make()
    t = walking(ctl)
    walked = ctl.step(sensors(t), t)
    last_state = t
    t = last_state + 0.06  # 60 ms without joint state: past state_timeout, inside state_damp_timeout
    result = ctl.step(sensors(last_state), t)
    assert result.mode is Mode.WALK and result.held
    assert result.command is walked.command
    assert len(result.events) == 1 and result.events[0].warning and not result.events[0].unsafe
    assert "joint state 60 ms old" in result.events[0].text and "holding the last command" in result.events[0].text
    calls = len(ctl.actor.calls)
    result = ctl.step(sensors(last_state), t + DT)
    assert result.held and not result.events  # one line per hold, not one per step
    assert len(ctl.actor.calls) == calls  # no policy step on a stale state
    result = ctl.step(sensors(t + 2 * DT), t + 2 * DT)
    assert result.mode is Mode.WALK and not result.held
    assert "fresh again" in result.events[0].text and ctl.holds == 1 and ctl.hold_reason == ""


def test_long_state_gap_damps_and_stays_damped():
    ctl = make(autostart=True)
    t = walking(ctl)
    last_state = t
    ctl.step(sensors(last_state), t)
    while (result := ctl.step(sensors(last_state), t)).mode is Mode.WALK:  # the node's steps go on, no state
        t += DT
    # The hold began at the first step past state_timeout (60 ms); damping once both rules hold.
    assert ctl.config.state_damp_timeout < t - last_state <= ctl.config.state_damp_timeout + DT
    assert not result.held
    np.testing.assert_array_equal(result.command.kp, 0.0)
    np.testing.assert_array_equal(result.command.kd, spec.DAMPING_KD)
    assert len(result.events) == 1 and result.events[0].unsafe and "state_damp_timeout 250 ms" in result.events[0].text
    # Fresh state again: still damped, no re-stand on its own (autostart is spent), no second log line.
    for _ in range(200):
        t += DT
        result = ctl.step(sensors(t), t)
        assert result.mode is Mode.DAMPING and not result.events
    assert ctl.request("stand", sensors(t), t)[0]


def test_forced_damping_during_autostart_says_what_the_operator_must_do():
    ctl = make(autostart=True, stand_duration=0.5, autostart_settle=0.1)
    t = 0.0
    while ctl.step(sensors(t), t).mode is Mode.PASSIVE:
        t += DT
    last_state = t
    while (result := ctl.step(sensors(last_state), t)).mode is not Mode.DAMPING:
        t += DT
    assert "autostart stopped: call ~/stand, then ~/walk" in result.events[0].text


def test_state_just_inside_the_timeout_keeps_walking():
    ctl = make()
    t = walking(ctl)
    result = ctl.step(sensors(t), t + 0.049)
    assert result.mode is Mode.WALK and not result.held


def test_stale_imu_or_feet_holds_then_damps_in_walk():
    for field in ("imu_t", "feet_t"):
        ctl = make()
        t = walking(ctl)
        assert ctl.step(sensors(t, **{field: t - 0.1}), t).held, field
        t += 0.2
        assert ctl.step(sensors(t, **{field: t - 0.3}), t).mode is Mode.DAMPING, field


def test_a_node_that_was_stalled_itself_holds_and_resumes_on_the_states_queued_meanwhile():
    # The busy-core case: the node's own loop did not run for 333 ms while the bridge went on publishing.
    ctl = make(autostart=True)
    t = walking(ctl)
    ctl.step(sensors(t), t)
    woke = t + 0.333
    result = ctl.step(sensors(t), woke)  # the first step after waking still holds the old state
    assert result.mode is Mode.WALK and result.held and result.events[0].warning
    result = ctl.step(sensors(woke + 0.004), woke + DT)  # the queued states taken meanwhile
    assert result.mode is Mode.WALK and not result.held and "fresh again" in result.events[0].text


def test_after_a_stall_of_its_own_the_node_damps_if_no_state_comes():
    ctl = make()
    t = walking(ctl)
    last_state = t
    ctl.step(sensors(t), t)
    t += 0.5  # the node slept half a second; the bridge is gone too
    first = t
    while (result := ctl.step(sensors(last_state), t)).mode is Mode.WALK:
        assert result.held
        t += DT
    assert result.mode is Mode.DAMPING
    assert t - first == pytest.approx(ctl.hold_before_damping, abs=DT)  # 200 ms of its own hold, not more


def test_stand_up_ignores_imu_but_not_joint_state():
    ctl = make()
    ctl.request("stand", sensors(0.0), 0.0)
    assert not ctl.step(Sensors(joints=sensors(0.5).joints), 0.5).held
    assert ctl.step(Sensors(joints=sensors(0.5).joints), 0.6).held
    assert ctl.step(Sensors(joints=sensors(0.5).joints), 0.8).mode is Mode.DAMPING  # 200 ms held since 0.6


def test_a_hold_pauses_the_stand_up_ramp_and_it_resumes_where_it_stopped():
    ctl = make(stand_duration=1.0)
    ctl.request("stand", sensors(0.0), 0.0)
    ctl.step(sensors(0.4), 0.4)
    held = ctl.step(sensors(0.4), 0.5)  # 100 ms gap: hold at the ramp's point at 0.5 s
    assert held.held
    np.testing.assert_allclose(held.command.q, ctl._ramp.target(0.5))
    np.testing.assert_allclose(ctl.step(sensors(0.4), 0.6).command.q, held.command.q)  # frozen while held
    resumed = ctl.step(sensors(0.65), 0.65)  # fresh after a 150 ms hold: the ramp goes on from 0.5 s
    assert not resumed.held
    np.testing.assert_allclose(resumed.command.q, held.command.q)
    assert not ctl.standing(1.1) and ctl.standing(1.16)  # the ramp ends 150 ms later than planned


def test_implausible_state_damps_at_once():
    ctl = make()
    t = walking(ctl)
    ctl.step(sensors(t), t)
    bad = dataclasses.replace(sensors(t), invalid=("joint state has a non-finite position", t + 0.001))
    result = ctl.step(bad, t + DT)
    assert result.mode is Mode.DAMPING and "implausible state" in result.events[0].text
    # A valid state after the invalid one does not count as invalid any more.
    ok = dataclasses.replace(sensors(t + 0.002), invalid=("old", t + 0.001))
    assert ok.implausible() is None


@settings(max_examples=200, deadline=None)
@given(gaps=st.lists(st.floats(min_value=0.0, max_value=0.4), min_size=1, max_size=30))
def test_every_state_gap_gives_walk_hold_or_damping_by_its_length(gaps):
    """The ladder for any sequence of gaps (each step sees the state of the step before, `gap` old): fresh ->
    walk, past state_timeout -> the last walk command held, past state_damp_timeout once the node has held for
    state_damp_timeout - state_timeout -> damping; never a stiff command after that without a request."""
    ctl = make()
    t = walking(ctl)
    last_walk = ctl.step(sensors(t), t).command
    damped = False
    hold_since = None
    for gap in gaps:
        received = t
        t += gap
        gap = t - received  # the age the controller sees, rounding included
        result = ctl.step(sensors(received), t)
        if gap <= ctl.config.state_timeout:
            hold_since = None
        elif hold_since is None:
            hold_since = t
        if damped or (gap > ctl.config.state_damp_timeout and t - hold_since >= ctl.hold_before_damping):
            damped = True
            assert result.mode is Mode.DAMPING
            np.testing.assert_array_equal(result.command.kp, 0.0)
        elif gap > ctl.config.state_timeout:
            assert result.held and result.command is last_walk
        else:
            assert result.mode is Mode.WALK and not result.held
            last_walk = result.command


def test_damp_timeout_must_lie_above_the_hold_timeout():
    assert any("state_damp_timeout" in p for p in ControllerConfig(state_damp_timeout=0.04).problems())
    assert any("state_damp_timeout" in p for p in ControllerConfig(state_damp_timeout=0.6).problems())


def test_fall_damps():
    ctl = make()
    t = walking(ctl)
    tilted = np.array([math.cos(0.6), math.sin(0.6), 0.0, 0.0])  # 69 deg roll
    result = ctl.step(sensors(t, quat=tilted), t)
    assert result.mode is Mode.DAMPING and "tilted 69 deg" in result.events[-1].text


def test_non_finite_action_damps():
    ctl = make(FixedActor(np.full(12, math.nan)))
    t = walking(ctl)
    result = ctl.step(sensors(t), t)
    assert result.mode is Mode.DAMPING
    np.testing.assert_array_equal(result.command.kp, 0.0)


def test_autostart_waits_for_steady_state_then_stands_then_walks():
    ctl = make(autostart=True, stand_duration=0.5, autostart_settle=0.2)
    assert ctl.step(Sensors(), 0.0).mode is Mode.PASSIVE  # nothing to stand from yet
    assert ctl.step(sensors(0.02), 0.02).mode is Mode.PASSIVE  # first state: not steady yet
    assert ctl.step(sensors(0.1), 0.2).mode is Mode.PASSIVE  # a 100 ms gap restarts the wait
    t = 0.2
    while (result := ctl.step(sensors(t), t)).mode is Mode.PASSIVE:
        t += DT
    assert t == pytest.approx(0.4) and "autostart: state steady" in result.events[0].text
    assert result.mode is Mode.STAND_UP
    modes = []
    while t < 1.0:
        t += DT
        modes.append(ctl.step(sensors(t, q=spec.DEFAULT_JOINT_POS), t).mode)
    assert modes[-1] is Mode.WALK
    first_walk = modes.index(Mode.WALK)
    assert first_walk * DT >= 0.5 - DT  # not before the ramp is done


def test_a_request_cancels_autostart():
    ctl = make(autostart=True, stand_duration=0.1, autostart_settle=0.1)
    ctl.request("damp", sensors(0.0), 0.0)
    for i in range(20):
        assert ctl.step(sensors(i * DT), i * DT).mode is Mode.DAMPING


@pytest.fixture(scope="module")
def random_bundle(tmp_path_factory) -> PolicyBundle:
    return PolicyBundle.load(export_random_bundle(tmp_path_factory.mktemp("bundle") / "random"))


def test_real_bundle_walks_with_targets_inside_the_safe_limits(random_bundle):
    ctl = Controller(random_bundle, ControllerConfig())
    t = walking(ctl)
    for _ in range(20):
        result = ctl.step(sensors(t, q=spec.DEFAULT_JOINT_POS), t)
        assert result.mode is Mode.WALK
        assert np.all(result.command.q >= spec.SAFE_POSITION_LOWER)
        assert np.all(result.command.q <= spec.SAFE_POSITION_UPPER)
        assert result.status_prob.shape == (13,) and abs(result.status_prob.sum() - 1.0) < 1e-5
        t += DT
