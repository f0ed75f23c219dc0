"""The masking env (impaired_loco/train/env.py): steps, observations, pinned faults and dynamics, randomization, episode
scoring."""

import mujoco
import numpy as np
import pytest
import torch

from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode
from impaired_loco.model import load_model
from impaired_loco.train import scenarios
from impaired_loco.train.env import (
    DYNAMICS_DIM,
    NUM_MASK_CLASSES,
    PRIV_DIM,
    EnvConfig,
    Go1MaskingEnv,
    nominal_env_config,
    log_uniform,
    restitution_to_damping_ratio,
)


def test_env_scores_finished_episodes_by_tracking_error_and_falls(small_env):
    env, b = small_env, small_env.buf
    sampler = env.fault_sampler
    before = sampler.error.copy()
    ids = np.array([0, 1, 2])
    b.scenario_mask[ids], b.scenario_mode[ids] = [3, 3, 0], [FaultMode.ZERO_TORQUE, FaultMode.LOCKED, 0]
    b.track_sq[ids], b.track_steps[ids] = [0.25 * 100, 0.0, 0.0], [100, 50, 0]
    env._score_episodes(ids, fell=np.array([False, True, False] + [False] * (env.num_envs - 3)))
    zero_torque, locked = scenarios.condition_index(np.array([3, 3]), np.array([FaultMode.ZERO_TORQUE,
                                                                                 FaultMode.LOCKED]))
    k = sampler.smoothing
    assert sampler.error[zero_torque] == pytest.approx(before[zero_torque] + k * (0.5 - before[zero_torque]))
    assert sampler.error[locked] == pytest.approx(before[locked] + k * (1.0 - before[locked]))  # it fell
    assert sampler.error[0] == before[0]  # an episode that never reached its condition says nothing
    sampler.error[:] = before


def test_restitution_substitute_mapping():
    assert restitution_to_damping_ratio(np.array([0.0]))[0] == pytest.approx(1.0)
    zeta = restitution_to_damping_ratio(np.array([0.4]))[0]
    assert np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2)) == pytest.approx(0.4, rel=1e-6)


@pytest.fixture(scope="module")
def small_env():
    env = Go1MaskingEnv(EnvConfig(num_envs=8, seed=3))
    yield env
    env.close()


def test_env_step_shapes_and_privileged_kept_apart(small_env):
    obs, rew, done, extras = small_env.step(torch.zeros(8, 12))
    assert obs["obs"].shape == (8, 65) and obs["history"].shape == (8, 30, 65)
    assert obs["priv"].shape[1] == PRIV_DIM == 16 + DYNAMICS_DIM + 3 and rew.shape == (8,) and done.shape == (8,)
    assert "time_outs" in extras
    # The actor observation is exactly what the shared builder made; privileged state lives elsewhere.
    np.testing.assert_array_equal(obs["obs"].numpy(), small_env.pipeline.history[:, -1])


def test_an_aged_observation_reads_one_of_the_last_physics_steps_and_a_reset_env_its_new_state():
    env = Go1MaskingEnv(nominal_env_config(num_envs=64, seed=1, max_state_age_substeps=2))
    try:
        env.step(torch.zeros(64, 12))
        aged = np.arange(64) >= 8
        state, sensordata = env._observed_state(aged)
        ends = env._state_out[:, spec.CONTROL_DECIMATION - 3 :]  # the last three physics steps of each env
        age = [next(k for k in range(3) if np.array_equal(state[i], ends[i, 2 - k])) for i in range(64)]
        assert set(age[:8]) == {0} and set(age[8:]) == {0, 1, 2}
        np.testing.assert_array_equal(sensordata[0], env.buf.sensordata[0])
    finally:
        env.close()


def dynamics_part(priv: np.ndarray) -> np.ndarray:
    return priv[:, -DYNAMICS_DIM - 3 : -3]


def test_the_privileged_observation_ends_with_the_true_trunk_velocity(small_env):
    env = small_env
    env.step(torch.zeros(8, 12))
    np.testing.assert_array_equal(env.privileged()[:, -3:], env.buf.sensordata[:, env.ids.sensor["trunk_linvel"]])


def test_the_privileged_observation_carries_the_dynamics_drawn_and_pinned(small_env):
    env = small_env
    dyn = dynamics_part(env.privileged())
    damping = np.array([m.dof_damping[env.ids.qvel_joints].mean() for m in env.models])
    np.testing.assert_allclose(dyn[:, 0], damping - 1.0)  # (value - centre 1.0) / scale 1.0
    assert np.ptp(dyn[:, 0]) > 0.1  # drawn per episode, not a constant
    env.pin_dynamics(joint_damping=np.full(8, 2.0), payload=np.full(8, 3.0))
    dyn = dynamics_part(env.privileged())
    np.testing.assert_allclose(dyn[:, 0], 1.0)
    np.testing.assert_allclose(dyn[:, 5], 1.0)  # (3 kg - 1) / 2
    np.testing.assert_allclose(dyn[:, 6:], 0.0)  # pinned payload sits at the trunk's CoM


def test_pinned_faults_act_on_the_actuators(small_env):
    env = small_env
    knee = spec.resolve_joint("FL_calf").index
    masks = np.array([0, knee + 1, knee + 1, 0, 0, 0, 0, 0])
    modes = np.array([0, FaultMode.ZERO_TORQUE, FaultMode.LOCKED, 0, 0, 0, 0, 0])
    env.fixed_scenarios = (masks, modes, np.where(masks > 0, 3, -1), np.where(masks > 0, 6, -1))
    env.fixed_command = np.array([1.0, 0, 0])
    env.restart()
    for _ in range(2):
        env.step(torch.zeros(8, 12))
    assert env.buf.mask.tolist()[:3] == [0, 0, 0]
    env.step(torch.zeros(8, 12))  # the onset: after 3 policy steps the fault acts on the next physics step
    q_at_onset = env.buf.state[2, 1:20][env.ids.qpos_joints[knee]]
    assert env.buf.mask.tolist()[:3] == [0, knee + 1, knee + 1]
    assert env.models[1].actuator_gainprm[knee, 0] == 0.0 and np.all(env.models[1].actuator_biasprm[knee, :3] == 0)
    assert env.models[2].actuator_gainprm[knee, 0] == spec.LOCK_KP
    assert env.buf.lock_angle[2] == pytest.approx(q_at_onset)
    priv = env.privileged()
    locked = 2 + NUM_MASK_CLASSES
    assert priv[1, 2 + knee + 1] == 1.0 and priv[1, locked] == 0.0 and priv[2, locked] == 1.0
    for _ in range(3):  # the faults end at step 6: the joint gets this episode's healthy motor board back
        env.step(torch.zeros(8, 12))
    assert env.buf.mask.tolist()[:3] == [0, 0, 0]
    for i in (1, 2):
        assert env.models[i].actuator_gainprm[knee, 0] == pytest.approx(spec.POLICY_KP * env.buf.kp_gain[i, knee])
        assert env.models[i].actuator_biasprm[knee, 2] == pytest.approx(-spec.POLICY_KD * env.buf.kd_gain[i, knee])
    assert env.privileged()[1, 2] == 1.0 and env.get_observations()["status"][1] == 0
    env.fixed_scenarios = None
    env.fixed_command = None


def test_log_uniform_draws_put_the_median_at_the_geometric_mean():
    draws = log_uniform(np.random.default_rng(0), 0.05, 2.0, 20000)
    assert draws.min() >= 0.05 and draws.max() <= 2.0
    assert np.median(draws) == pytest.approx(np.sqrt(0.05 * 2.0), rel=0.05)
    # As many draws in each factor-of-4 band: the model's 0.1 is as well covered as the grid's 1.0.
    assert np.mean(draws < 0.2) == pytest.approx(np.mean(draws > 0.5), abs=0.02)


def test_dynamics_are_drawn_per_episode_within_their_ranges(small_env):
    env, cfg = small_env, small_env.cfg
    env.restart()
    dofs = env.ids.qvel_joints
    damping = np.array([m.dof_damping[dofs] for m in env.models])
    assert np.all(damping >= cfg.joint_damping_range[0]) and np.all(damping <= cfg.joint_damping_range[1])
    assert np.ptp(damping[:, 0]) > 0.0  # differs between envs
    friction = np.array([m.dof_frictionloss[dofs] for m in env.models])
    assert np.all(friction >= cfg.joint_friction_range[0]) and np.all(friction <= cfg.joint_friction_range[1])
    lo, hi = cfg.motor_strength_range[0] * cfg.kp_error_range[0], cfg.motor_strength_range[1] * cfg.kp_error_range[1]
    assert np.all(env.buf.kp_gain >= lo) and np.all(env.buf.kp_gain <= hi)
    assert np.all(np.abs(env.buf.bias_q) <= cfg.bias_joint_pos)
    condims = [m.geom_condim[env.ids.foot_geoms[0]] for m in env.models]
    assert condims.count(6) == round(cfg.full_contact_share * env.num_envs) and condims.count(3) > 0


def test_a_share_of_the_condim_6_envs_gets_the_models_elliptic_cones_and_its_solver():
    as_written = load_model("full")
    env = Go1MaskingEnv(EnvConfig(num_envs=8, seed=3, full_contact_share=0.5, elliptic_cone_share=0.25))
    try:
        cones = [int(m.opt.cone) for m in env.models]
        assert cones == [int(mujoco.mjtCone.mjCONE_ELLIPTIC)] * 2 + [int(mujoco.mjtCone.mjCONE_PYRAMIDAL)] * 6
        for m in env.models[:2]:
            assert m.geom_condim[env.ids.foot_geoms[0]] == 6
            assert (m.opt.iterations, m.opt.ls_iterations) == (as_written.opt.iterations, as_written.opt.ls_iterations)
        assert env.models[2].opt.iterations == 4
        obs, _, _, _ = env.step(torch.zeros(8, 12))
        assert torch.isfinite(obs["obs"]).all()
    finally:
        env.close()
    with pytest.raises(ValueError, match="elliptic cones go on condim-6 feet"):
        Go1MaskingEnv(EnvConfig(num_envs=8, seed=3, full_contact_share=0.25, elliptic_cone_share=0.5))


def test_nominal_config_leaves_the_model_as_built():
    env = Go1MaskingEnv(nominal_env_config(num_envs=2, seed=0))
    try:
        dofs = env.ids.qvel_joints
        for m in env.models:
            np.testing.assert_array_equal(m.dof_damping[dofs], env.base_model.dof_damping[dofs])
            np.testing.assert_array_equal(m.dof_frictionloss[dofs], env.base_model.dof_frictionloss[dofs])
            np.testing.assert_array_equal(m.body_ipos, env.base_model.body_ipos)
        np.testing.assert_array_equal(env.buf.kp_gain, 1.0)
        assert np.all(env.buf.bias_q == 0.0) and np.all(env.buf.end_step == -1)
    finally:
        env.close()
