"""The shared observation builder: layout, gravity, history and action bookkeeping."""

import numpy as np
import pytest

from impaired_loco import gait
from impaired_loco import observation as obs_mod
from impaired_loco import robot_spec as spec


def _observe(pipe, n=1, q=None, force=0.0, cmd=(1.0, 0.0, 0.0)):
    q = spec.DEFAULT_JOINT_POS if q is None else q
    return pipe.observe(
        np.tile(q, (n, 1)), np.zeros((n, 12)), np.zeros((n, 3)), np.tile([1.0, 0, 0, 0], (n, 1)),
        np.full((n, 4), force), np.tile(cmd, (n, 1)),
    )


def test_layout_is_contiguous_and_matches_obs_dim():
    layout = obs_mod.layout()
    assert layout[0]["start"] == 0
    for a, b in zip(layout, layout[1:]):
        assert b["start"] == a["start"] + a["size"]
    assert layout[-1]["start"] + layout[-1]["size"] == obs_mod.OBS_DIM == obs_mod.OBS_SCALE.size


def test_projected_gravity_upright_and_rolled():
    np.testing.assert_allclose(obs_mod.projected_gravity(np.array([[1.0, 0, 0, 0]])), [[0, 0, -1]], atol=1e-12)
    # Rolled 90 degrees about x (left side down): gravity points along +y... of the trunk frame.
    q = np.array([[np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]])
    np.testing.assert_allclose(obs_mod.projected_gravity(q), [[0, -1, 0]], atol=1e-12)


def test_terms_land_where_the_layout_says():
    pipe = obs_mod.ObservationPipeline(1)
    q = spec.DEFAULT_JOINT_POS + 0.1
    obs = _observe(pipe, q=q, force=10.0, cmd=(1.0, 0.5, -0.4))[0]
    at = {t["name"]: slice(t["start"], t["start"] + t["size"]) for t in obs_mod.layout()}
    np.testing.assert_allclose(obs[at["joint_pos"]], 0.1, atol=1e-6)
    np.testing.assert_allclose(obs[at["foot_contact"]], 1.0)
    np.testing.assert_allclose(obs[at["command"]], [2.0, 1.0, -0.1], atol=1e-6)
    np.testing.assert_allclose(obs[at["gait_clock"]], gait.clock_inputs(np.zeros(1))[0], atol=1e-6)


def test_history_starts_full_of_first_observation_then_rolls():
    pipe = obs_mod.ObservationPipeline(2, history_length=4)
    first = _observe(pipe, n=2)
    assert np.all(pipe.history == first[:, None, :])
    pipe.record_action(np.ones((2, 12)))
    second = _observe(pipe, n=2)
    np.testing.assert_array_equal(pipe.history[:, -1], second)
    np.testing.assert_array_equal(pipe.history[:, -2], first)
    pipe.reset(np.array([1]))
    third = _observe(pipe, n=2)
    assert np.all(pipe.history[1] == third[1])
    np.testing.assert_array_equal(pipe.history[0, -2], second[0])


def test_record_action_shifts_clips_and_advances_clock():
    pipe = obs_mod.ObservationPipeline(1)
    pipe.record_action(np.full((1, 12), 10.0))
    pipe.record_action(np.full((1, 12), -1.0))
    np.testing.assert_allclose(pipe.prev_action, obs_mod.ACTION_CLIP)
    np.testing.assert_allclose(pipe.last_action, -1.0)
    assert pipe.phase[0] == pytest.approx(2 * gait.GAIT_FREQUENCY * spec.CONTROL_DT)


def test_action_to_target_stays_inside_safe_limits():
    target = obs_mod.action_to_target(np.full(12, 100.0))
    assert np.all(target <= spec.SAFE_POSITION_UPPER) and np.all(target >= spec.SAFE_POSITION_LOWER)
    np.testing.assert_allclose(obs_mod.action_to_target(np.zeros(12)), spec.DEFAULT_JOINT_POS)


def test_trot_clock_pairs_diagonal_feet_and_contact_is_smooth():
    phase = np.linspace(0, 1, 50, endpoint=False)
    c = gait.desired_contact(phase)
    np.testing.assert_allclose(c[:, 0], c[:, 3])  # FR with RL
    np.testing.assert_allclose(c[:, 1], c[:, 2])  # FL with RR
    assert c[12, 0] > 0.99 and c[37, 0] < 0.01  # mid-stance and mid-swing of the FR foot
    assert np.all((c >= 0) & (c <= 1))
