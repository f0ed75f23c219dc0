"""Reward terms (impaired_loco/train/rewards.py): the weights table, which terms count when, the caps."""

import numpy as np
import pytest

from impaired_loco.train import rewards


def test_reward_weights_and_terms_have_the_same_keys():
    assert set(rewards.WEIGHTS) == set(rewards.TERMS)
    assert rewards.GAIT_TERMS <= set(rewards.WEIGHTS) and rewards.FAULT_TERMS <= set(rewards.WEIGHTS)
    assert not rewards.GAIT_TERMS & rewards.FAULT_TERMS


def reward_inputs(n: int, **overrides: np.ndarray) -> rewards.RewardInputs:
    """n envs walking at their 1.0 m/s command, upright, feet on the ground; `overrides` replace fields."""
    fields = dict(
        command=np.tile([1.0, 0, 0], (n, 1)), base_lin_vel=np.tile([1.0, 0, 0], (n, 1)), base_ang_vel=np.zeros((n, 3)),
        gravity=np.tile([0, 0, -1.0], (n, 1)), torques=np.zeros((n, 12)), action=np.zeros((n, 12)),
        last_action=np.zeros((n, 12)), joint_pos_error=np.zeros((n, 12)), first_contact=np.zeros((n, 4), bool),
        air_time=np.zeros((n, 4)), foot_force=np.zeros((n, 4)), foot_vel_xy=np.zeros((n, 4)),
        foot_height=np.zeros((n, 4)), desired_contact=np.zeros((n, 4)), swing_progress=np.zeros((n, 4)),
    )
    return rewards.RewardInputs(**{**fields, **overrides})


def test_gait_terms_count_only_in_normal_scenarios():
    r = reward_inputs(2, foot_height=np.full((2, 4), 0.2), desired_contact=np.full((2, 4), 0.5),
                      swing_progress=np.ones((2, 4)))
    total, parts = rewards.compute(r, normal=np.array([True, False]), dt=0.02)
    for name in rewards.GAIT_TERMS:
        assert parts[name][1] == 0.0
        assert parts[name][0] != 0.0
    assert total[0] != total[1]


def test_fault_terms_count_only_while_a_joint_is_impaired_and_punish_overshoot():
    speed = np.array([1.0, 1.2, 1.0, 1.2])
    r = reward_inputs(4, base_lin_vel=np.stack([speed, np.zeros(4), np.zeros(4)], axis=1))
    _, parts = rewards.compute(r, normal=np.array([True, True, False, False]), dt=0.02)
    for name in rewards.FAULT_TERMS:
        assert parts[name][0] == parts[name][1] == 0.0
        assert parts[name][3] != 0.0
    broad = parts["tracking_lin_vel"]
    sharp = parts["fine_tracking_lin_vel"]
    # 0.2 m/s too fast: the broad term keeps 85 %, the fine term under half.
    assert broad[1] / broad[0] == pytest.approx(np.exp(-0.04 / rewards.TRACKING_SIGMA))
    assert sharp[3] / sharp[2] == pytest.approx(np.exp(-0.04 / rewards.FINE_TRACKING_SIGMA)) and sharp[3] / sharp[2] < 0.5
    over = parts["fault_overshoot"]
    assert over[2] == 0.0 and over[3] == pytest.approx(rewards.WEIGHTS["fault_overshoot"] * 0.2 * 0.02)


def test_the_overshoot_term_charges_only_speed_beyond_the_command_along_it():
    command = np.array([[1.0, 0, 0], [1.0, 0, 0], [0.0, 0.3, 0], [0.0, 0, 0.5], [-0.3, 0, 0]])
    velocity = np.array([[0.6, 0, 0], [1.3, 0.5, 0], [0.2, 0.5, 0], [0.4, 0, 0], [-0.5, 0, 0]])
    r = reward_inputs(5, command=command, base_lin_vel=velocity)
    # Slower than commanded: free; sideways drift: not overshoot; standing (turning on the spot) is left to the
    # tracking terms; backward counts along the backward command.
    np.testing.assert_allclose(rewards.fault_overshoot(r), [0.0, 0.3, 0.2, 0.0, 0.2], atol=1e-12)


def test_air_time_pays_up_to_its_cap_and_no_more():
    r = reward_inputs(4, first_contact=np.ones((4, 4), bool), desired_contact=np.ones((4, 4)),
                      air_time=np.repeat([[0.1], [0.25], [rewards.AIR_TIME_MAX], [1.0]], 4, axis=1))
    paid = rewards.feet_air_time(r)
    np.testing.assert_allclose(paid[:3], 4 * (np.array([0.1, 0.25, rewards.AIR_TIME_MAX]) - rewards.AIR_TIME_TARGET))
    assert paid[3] == paid[2]  # a one-second stride earns what the cap does
