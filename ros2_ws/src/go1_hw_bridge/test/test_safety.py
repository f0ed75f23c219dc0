"""Safety layer: clamps, torque limit, PowerProtect (the SDK's counter, by hand), tilt."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impaired_loco import robot_spec as spec

from go1_hw_bridge.safety import SafetyConfig, SafetyLayer
from go1_hw_bridge.signals import JointTargets, RobotState

N = spec.NUM_JOINTS


def state(q=None, dq=None, tau_est=None, quat=(1.0, 0.0, 0.0, 0.0)) -> RobotState:
    q = spec.DEFAULT_JOINT_POS.copy() if q is None else np.asarray(q, dtype=float)
    return RobotState(
        stamp=0.0, q=q, dq=np.zeros(N) if dq is None else np.asarray(dq, dtype=float),
        tau_est=np.zeros(N) if tau_est is None else np.asarray(tau_est, dtype=float),
        quaternion=None if quat is None else np.asarray(quat, dtype=float),
    )


def targets(q=None, kp=0.0, kd=0.0, tau=0.0, dq=0.0) -> JointTargets:
    q = spec.DEFAULT_JOINT_POS.copy() if q is None else np.asarray(q, dtype=float)
    return JointTargets(q, np.full(N, dq, dtype=float), np.full(N, kp, dtype=float), np.full(N, kd, dtype=float),
                        np.full(N, tau, dtype=float))


def test_position_targets_are_clamped_to_the_safe_limits_with_margin():
    layer = SafetyLayer(SafetyConfig(position_margin=0.05))
    far = targets(q=np.full(N, 10.0), kp=20.0)
    out = layer.filter(far, None).targets
    np.testing.assert_allclose(out.q, spec.SAFE_POSITION_UPPER - 0.05)
    out = layer.filter(targets(q=np.full(N, -10.0), kp=20.0), None).targets
    np.testing.assert_allclose(out.q, spec.SAFE_POSITION_LOWER + 0.05)
    assert layer.counters["position_clamped"] == 2
    # the SAFE limits are inside both the URDF and the SDK limits
    assert np.all(spec.SAFE_POSITION_UPPER <= spec.SDK_POSITION_UPPER)
    assert np.all(spec.SAFE_POSITION_LOWER >= spec.POSITION_LOWER)


def test_a_damping_commands_unused_position_is_not_counted_as_clamped():
    layer = SafetyLayer(SafetyConfig())
    layer.filter(JointTargets.damping(), None)  # q zeros (outside the calf's range) under kp = 0
    layer.filter(JointTargets.passive(spec.LYING_JOINT_POS), None)
    assert layer.counters["position_clamped"] == 0 and layer.counters["velocity_clamped"] == 0


def test_gains_and_velocity_targets_are_capped():
    layer = SafetyLayer(SafetyConfig(kp_max=100.0, kd_max=4.0))
    out = layer.filter(targets(kp=500.0, kd=50.0, dq=1e3), None).targets
    assert np.all(out.kp == 100.0) and np.all(out.kd == 4.0)
    # what dq* adds on its own, kd dq*, within the torque limit (4 x 30.1 rad/s would be 120 N m)
    np.testing.assert_allclose(out.dq * out.kd, spec.TORQUE_LIMIT, rtol=1e-8)
    assert np.all(out.dq * out.kd <= spec.TORQUE_LIMIT)
    assert layer.counters["gain_clamped"] == 1 and layer.counters["velocity_clamped"] == 1
    np.testing.assert_allclose(layer.filter(targets(kd=0.5, dq=1e3), None).targets.dq, spec.VELOCITY_LIMIT)


def test_feed_forward_is_clamped_to_the_scaled_torque_limit():
    layer = SafetyLayer(SafetyConfig(torque_limit_scale=0.5))
    out = layer.filter(targets(tau=100.0), state()).targets
    np.testing.assert_allclose(out.tau, 0.5 * spec.TORQUE_LIMIT)


def test_stiffness_term_is_bounded_by_moving_the_target_towards_the_joint():
    layer = SafetyLayer(SafetyConfig())
    s = state()
    q_far = s.q + 2.0  # kp 60 * 2 rad = 120 N m asked for
    out = layer.filter(targets(q=q_far, kp=60.0), s).targets
    # the target is as far as the limit allows for the worst true state: the joint kp (position_error + 1 rad/s x
    # state_age) further back
    error_q, _ = layer.config.limits.state_error(s.dq)
    np.testing.assert_allclose(60.0 * (out.q - s.q + error_q), spec.TORQUE_LIMIT, rtol=1e-8)
    assert np.all(out.kp == 60.0) and np.all(np.sign(out.q - s.q) == 1.0)  # full stiffness, pulling the same way
    assert layer.counters["torque_limited"] == 1


def test_limit_only_takes_away_what_was_asked():
    layer = SafetyLayer(SafetyConfig())
    s = state(dq=np.full(N, 3.0))
    # kd 5 * (0 - 3) = -15 N m damping; feed-forward +10 with it; kp term -20: total -25 > 23.7 on hip/thigh
    t = targets(q=s.q - 20.0 / 60.0, kp=60.0, kd=5.0, tau=-10.0)
    out = layer.filter(t, s).targets
    predicted = 60.0 * (out.q - s.q) + 5.0 * (out.dq - s.dq) + out.tau
    assert np.all(np.abs(predicted) <= spec.TORQUE_LIMIT + 1e-9)
    assert np.all(out.tau <= 0.0) and np.all(out.tau >= -10.0)  # feed-forward reduced, never reversed
    assert np.all(out.q <= s.q + 1e-12)  # position error reduced, never reversed
    # damping beyond the limit is limited too, by scaling kd: dq* stays 0 (moved towards the reported velocity, it
    # would push a joint that really stands still), and the bound holds for any velocity up to 10 + 1 rad/s
    fast = state(dq=np.full(N, 10.0))
    damp = layer.filter(JointTargets.damping(fast.q), fast).targets
    np.testing.assert_array_equal(damp.tau, 0.0)
    np.testing.assert_array_equal(damp.dq, 0.0)
    np.testing.assert_array_equal(damp.kp, 0.0)
    brake = damp.kd * (10.0 + layer.config.velocity_error)
    assert np.all(brake <= spec.TORQUE_LIMIT) and np.all(brake > 0.99 * spec.TORQUE_LIMIT)
    assert np.all(damp.kd < spec.DAMPING_KD)


def test_power_protect_follows_the_sdk_counter():
    layer = SafetyLayer(SafetyConfig(power_protect_factor=1))  # 100 W
    hot = state(dq=np.full(N, 1.0), tau_est=np.full(N, 10.0))  # 12 x 10 W = 120 W
    cool = state()
    cmd = targets(kp=20.0)
    trips = [layer.filter(cmd, hot).trip for _ in range(5)]
    assert trips == [None] * 5 and layer.power_count == 5
    assert layer.filter(cmd, cool).trip is None and layer.power_count == 4  # one cool cycle: count down
    assert layer.filter(cmd, hot).trip is None and layer.power_count == 5
    trip = layer.filter(cmd, hot).trip  # count 6 > 5
    assert trip is not None and trip.kind == "power_protect" and "120 W" in trip.message
    assert layer.filter(cmd, hot).power == pytest.approx(120.0)


def test_power_protect_off_and_factor_scale():
    assert SafetyConfig(power_protect_factor=9).power_limit == 900.0
    layer = SafetyLayer(SafetyConfig(power_protect_factor=0))
    hot = state(dq=np.full(N, 10.0), tau_est=np.full(N, 30.0))
    assert all(layer.filter(targets(), hot).trip is None for _ in range(20))


def test_tilt_trips_beyond_the_limit_only_with_an_imu():
    layer = SafetyLayer(SafetyConfig(tilt_limit_deg=60.0))
    def roll(deg):
        half = math.radians(deg) / 2
        return (math.cos(half), math.sin(half), 0.0, 0.0)
    assert layer.filter(targets(), state(quat=roll(55.0))).trip is None
    trip = layer.filter(targets(), state(quat=roll(65.0))).trip
    assert trip.kind == "tilt" and "65 deg" in trip.message
    assert layer.filter(targets(), state(quat=None)).trip is None
    assert SafetyLayer(SafetyConfig(tilt_limit_deg=0.0)).filter(targets(), state(quat=roll(170.0))).trip is None


def test_config_validation():
    assert SafetyConfig().problems() == []
    assert SafetyConfig().tilt_limit_deg == pytest.approx(math.degrees(spec.FALL_TILT))
    for bad in (dict(torque_limit_scale=0.0), dict(torque_limit_scale=1.5), dict(power_protect_factor=11),
                dict(kp_max=-1.0), dict(position_margin=2.0), dict(tilt_limit_deg=float("nan")),
                dict(velocity_error=-1.0), dict(position_error=float("inf")), dict(state_age=float("nan"))):
        assert SafetyConfig(**bad).problems(), bad
    with pytest.raises(ValueError):
        SafetyLayer(SafetyConfig(torque_limit_scale=2.0))
