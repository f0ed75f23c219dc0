"""Training pieces: GAE oracle, rewards table, curriculum, scenarios, the masking env, bundles, smoke run."""

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from impaired_loco import observation as obs_mod
from impaired_loco import policy_bundle
from impaired_loco import robot_spec as spec
from impaired_loco.diagnosis import DiagnosisConfig, DiagnosisFilter
from impaired_loco.faults import FaultMode
from impaired_loco.model import load_model
from impaired_loco.train import rewards, scenarios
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
from impaired_loco.train.export import export_random_bundle, git_commit as export_git_commit
from impaired_loco.train.ppo import PPO, ActorCritic, PPOConfig, compute_gae


def test_gae_matches_hand_computation():
    # Two steps, one env, gamma 0.5, lambda 0.5, episode ends after step 1.
    rewards_ = torch.tensor([[1.0], [2.0]])
    values = torch.tensor([[0.5], [1.0]])
    dones = torch.tensor([[False], [True]])
    returns, adv = compute_gae(rewards_, values, dones, torch.tensor([3.0]), gamma=0.5, lam=0.5)
    # t=1: delta = 2 - 1 = 1 (done: no bootstrap); A1 = 1.
    # t=0: delta = 1 + 0.5 * 1.0 - 0.5 = 1.0; A0 = 1.0 + 0.25 * 1 = 1.25.
    np.testing.assert_allclose(adv[:, 0], [1.25, 1.0])
    np.testing.assert_allclose(returns[:, 0], [1.75, 2.0])


def test_the_student_update_moves_only_the_student_and_closes_the_action_gap():
    torch.manual_seed(0)
    ac = ActorCritic(PPOConfig(student_batch=256), obs_mod.OBS_DIM, PRIV_DIM, PRIV_DIM + 1, 12)
    ppo = PPO(ac, PPOConfig(student_batch=256, student_fraction=1.0))
    obs, priv = torch.randn(256, obs_mod.OBS_DIM), torch.randn(256, PRIV_DIM)
    history, status = torch.randn(256, obs_mod.HISTORY_LENGTH, obs_mod.OBS_DIM), torch.randint(0, 13, (256,))
    frozen = {n: p.detach().clone() for n, p in ac.named_parameters() if not n.startswith("student.")}
    first = ppo.update_student(obs, history, priv, status)
    for _ in range(30):
        last = ppo.update_student(obs, history, priv, status)
    assert last["student/action_match"] < 0.5 * first["student/action_match"]
    for name, p in ac.named_parameters():
        if name in frozen:
            assert torch.equal(p, frozen[name]) and p.grad is None, name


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


def test_curriculum_levels_follow_the_papers_order():
    assert list(scenarios.level_masks(0)) == [0]
    knees = [j + 1 for j in spec.joint_type_indices("calf")]
    assert list(scenarios.level_masks(1)) == [0] + knees
    assert len(scenarios.level_masks(3)) == 13


def test_curriculum_advances_only_after_window_and_threshold():
    cur = scenarios.Curriculum(thresholds=(1.0, 2.0, 3.0), window=3, min_iterations=5)
    for _ in range(4):
        assert not cur.update(5.0)
    assert cur.update(5.0) and cur.level == 1
    for _ in range(10):
        cur.update(1.5)
    assert cur.level == 1  # 1.5 does not pass the level-1 threshold of 2.0
    state = cur.state_dict()
    other = scenarios.Curriculum(thresholds=(1.0, 2.0, 3.0), window=3, min_iterations=5)
    other.load_state_dict(state)
    assert other.level == 1 and other.average == pytest.approx(1.5)


def test_final_level_draws_all_conditions_about_equally():
    rng = np.random.default_rng(0)
    masks, modes, onset, end = scenarios.draw_scenarios(rng, 26000, 3, 1000, 0.5, 0.02, 0.3, (1.0, 6.0))
    counts = np.bincount(masks, minlength=13)
    assert counts.min() > 0.9 * 2000 and counts.max() < 1.1 * 2000
    assert np.all(modes[masks == 0] == FaultMode.NORMAL) and np.all(onset[masks == 0] == -1)
    faulty = masks > 0
    assert set(np.unique(modes[faulty])) == {FaultMode.ZERO_TORQUE, FaultMode.LOCKED}
    assert 0.4 < np.mean(onset[faulty] == 0) < 0.6 and np.all(onset[faulty] < 750)
    ends = end > 0
    assert np.all(end[~faulty] == -1) and 0.25 < np.mean(ends[faulty]) < 0.35
    duration = end[ends] - np.maximum(onset[ends], 0)
    assert duration.min() >= 50 and duration.max() <= 300  # 1-6 s at 50 Hz


@settings(deadline=None, max_examples=200)
@given(level=st.integers(0, scenarios.NUM_LEVELS - 1),
       error=st.lists(st.floats(0.0, 5.0), min_size=scenarios.NUM_CONDITIONS, max_size=scenarios.NUM_CONDITIONS),
       adaptive=st.floats(0.0, 1.0))
def test_fault_sampler_draws_only_the_levels_faults_and_never_leaves_one_out(level, error, adaptive):
    sampler = scenarios.FaultSampler(adaptive=adaptive, error=np.array(error))
    p = sampler.fault_probabilities(level)
    masks = scenarios.level_masks(level)[1:]
    allowed = np.zeros(scenarios.NUM_CONDITIONS, dtype=bool)
    allowed[scenarios.condition_index(np.repeat(masks, 2), np.tile([FaultMode.ZERO_TORQUE, FaultMode.LOCKED],
                                                                  len(masks)))] = True
    assert np.all(p[~allowed] == 0.0) and p[0] == 0.0  # normal walking is drawn by mask id, not here
    if allowed.any():
        assert p.sum() == pytest.approx(1.0)
        assert np.all(p[allowed] >= (1.0 - adaptive) / allowed.sum() - 1e-12)


def test_fault_sampler_draws_the_hard_fault_more_and_keeps_normal_walkings_share():
    rr_thigh_zero_torque = scenarios.condition_index(np.array([spec.resolve_joint("RR_thigh").index + 1]),
                                                     np.array([FaultMode.ZERO_TORQUE]))[0]
    sampler = scenarios.FaultSampler(adaptive=0.5)
    sampler.update(np.full(500, rr_thigh_zero_torque), np.full(500, 3.0))  # capped at the fall's 1 m/s
    assert sampler.error[rr_thigh_zero_torque] == pytest.approx(1.0, abs=1e-3)
    masks, modes, _, _ = scenarios.draw_scenarios(np.random.default_rng(0), 26000, 3, 1000, 0.5, 0.02,
                                                  sampler=sampler)
    drawn = np.bincount(scenarios.condition_index(masks, modes), minlength=scenarios.NUM_CONDITIONS)
    normal_share = 1 / len(scenarios.level_masks(3))
    assert drawn[0] == pytest.approx(26000 * normal_share, rel=0.05)
    p = sampler.fault_probabilities(3)
    hard = sampler.error[rr_thigh_zero_torque] - 0.2 + sampler.floor  # its cost beyond normal walking's 0.2
    assert p[rr_thigh_zero_torque] == pytest.approx(0.5 / 24 + 0.5 * hard / (hard + 23 * sampler.floor))
    assert drawn[rr_thigh_zero_torque] == pytest.approx(26000 * (1 - normal_share) * p[rr_thigh_zero_torque],
                                                        rel=0.05)
    assert drawn[1:].min() > 0.8 * 26000 * (1 - normal_share) * 0.5 / 24
    other = scenarios.FaultSampler()
    other.load_state_dict(sampler.state_dict())
    assert np.array_equal(other.error, sampler.error)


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


def test_bundle_roundtrip_and_contract_check(tmp_path):
    path = export_random_bundle(tmp_path / "rand")
    bundle = policy_bundle.PolicyBundle.load(path)
    out = bundle.act(np.zeros(65), np.zeros((30, 65)))
    assert out.action.shape == (12,) and np.all(np.isfinite(out.action))
    assert out.status_prob.shape == (13,) and out.status_prob.sum() == pytest.approx(1.0, abs=1e-5)
    meta = json.loads((path / "metadata.json").read_text())
    meta["joint_names"] = list(reversed(meta["joint_names"]))
    (path / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(policy_bundle.BundleError, match="joint_names"):
        policy_bundle.PolicyBundle.load(path)
    with pytest.raises(policy_bundle.BundleError, match="no policy bundle"):
        policy_bundle.PolicyBundle.load(tmp_path / "missing")


@pytest.mark.parametrize("name", ["go1_fault_aware", "go1_baseline"])
def test_onnxruntime_backend_acts_like_torchscript(name):
    torchscript = policy_bundle.PolicyBundle.load(name)
    onnx = policy_bundle.PolicyBundle.load(name, backend="onnxruntime")
    rng = np.random.default_rng(0)
    for batch in ((), (5,)):
        obs, history = rng.normal(size=batch + (65,)), rng.normal(size=batch + (30, 65))
        a, b = torchscript.act(obs, history), onnx.act(obs, history)
        for field in ("action", "latent", "status_prob"):
            assert getattr(a, field).shape == getattr(b, field).shape
            np.testing.assert_allclose(getattr(a, field), getattr(b, field), atol=1e-4)
    with pytest.raises(policy_bundle.BundleError, match="valid: torchscript, onnxruntime"):
        policy_bundle.PolicyBundle.load(name, backend="tensorrt")


def test_smoke_training_run_exports_a_working_bundle(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "impaired_loco.train.cli", "train", "--smoke", "--no-progress", "--name", "smoke",
         "--log-dir", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "smoke ok" in proc.stdout
    assert (tmp_path / "smoke" / "latest.pt").is_file()
    # The bundle names the code it was trained with, recorded when training started.
    metadata = json.loads((tmp_path / "smoke" / "bundle" / "metadata.json").read_text())
    segments = metadata["training"]["code_commits"]
    assert [s["iteration"] for s in segments] == [0]
    assert metadata["commit"] == segments[0]["commit"] == export_git_commit()
    resumed = subprocess.run(
        [sys.executable, "-m", "impaired_loco.train.cli", "train", "--smoke", "--no-progress", "--name", "smoke",
         "--log-dir", str(tmp_path), "--resume"],
        capture_output=True, text=True, timeout=300,
    )
    assert resumed.returncode == 0 and "nothing to do" in resumed.stdout


def test_a_smoke_run_in_the_same_second_as_another_gets_a_folder_of_its_own(tmp_path, monkeypatch):
    import time

    from impaired_loco.train import cli

    monkeypatch.setattr(time, "strftime", lambda fmt, t: "smoke_20261222_070000")
    assert cli.fresh_smoke_name(tmp_path) == "smoke_20261222_070000"
    (tmp_path / "smoke_20261222_070000").mkdir()
    (tmp_path / "smoke_20261222_070000_1").mkdir()
    assert cli.fresh_smoke_name(tmp_path) == "smoke_20261222_070000_2"


def test_evaluation_covers_all_conditions_and_writes_table(tmp_path, monkeypatch):
    from impaired_loco.train import evaluate

    # Short episodes and a small grid: the suites' plumbing, not the policy's figures.
    monkeypatch.setattr(evaluate, "EPISODE_S", 3.0)
    monkeypatch.setattr(evaluate, "RECOVERY_END_S", 2.5)
    monkeypatch.setattr(evaluate, "RECOVERY_EPISODES", 1)
    monkeypatch.setattr(evaluate, "COMMANDS", {"lateral 0.3": (0.0, 0.3, 0.0)})
    monkeypatch.setattr(evaluate, "GRID_AXES", {"joint_damping": [2.0], "latency_ms": [20.0]})
    monkeypatch.setattr(evaluate, "GRID_CONDITIONS", ["normal", "FL_calf zero_torque"])
    bundle = policy_bundle.PolicyBundle.load(export_random_bundle(tmp_path / "rand"))
    result = evaluate.evaluate_all(bundle, evaluate.SUITES, episodes=1, seed=0, progress=False, grid_seeds=(7, 8))
    table = result["table"]["full"]
    assert len(table["rows"]) == 25 and result["table"]["training"]["variant"] == "training"
    assert {r["condition"] for r in table["rows"]} >= {"normal", "FL_calf zero_torque", "RR_hip locked"}
    for key in ("normal_rmse", "fault_avg_rmse", "fault_max_rmse", "falls", "estimator_accuracy"):
        assert key in table
    # An untrained policy does not walk: its RMSE is about the whole 1 m/s command.
    assert table["normal_rmse"] > 0.5
    est = table["estimator"]
    assert est["normal_steps"] > 0 and 0 <= est["false_alarm_steps"] <= est["normal_steps"]
    assert len(est["accuracy_locked_hips"]) == 4 and len(est["recovery_by_condition_max_s"]) == 24
    commands = result["commands"]
    assert len(commands["rows"]) == 1 + 24 and commands["rows"][0]["command"] == [0.0, 0.3, 0.0]
    assert all(r["condition"].endswith("@ 0.4") for r in commands["rows"][1:])
    grid = result["grid"]
    assert grid["cells"] == 4 and len(grid["rows"][0]["rmse"]) == 2 and grid["passed"] == 0
    assert grid["seeds"] == [7, 8]  # the grid's own seeds, not seed + k
    plots = evaluate.plot_traces([table], tmp_path)
    evaluate.write_markdown([result], tmp_path / "EVAL.md", plots)
    assert all(p.stat().st_size > 0 for p in plots)
    text = (tmp_path / "EVAL.md").read_text()
    assert "FL_calf zero_torque" in text and "Robustness grid" in text and "lateral 0.3" in text


def test_diagnosis_filter_holds_steady_through_flicker_and_follows_a_real_change():

    filt = DiagnosisFilter(13, num_envs=1, cfg=DiagnosisConfig(tau_s=0.1, hold_s=0.1, confidence=0.6))
    normal, knee = np.eye(13)[0], np.eye(13)[3]
    out = [int(filt.update(knee if t % 10 == 5 else normal)[0]) for t in range(100)]  # one-step flickers
    assert set(out) == {0}
    out = [int(filt.update(knee)[0]) for _ in range(30)]
    assert out[-1] == 3 and out.index(3) <= 10  # 0.2 s at 50 Hz
    out = [int(filt.update(normal)[0]) for _ in range(30)]
    assert out[-1] == 0
    unsure = np.full(13, 0.5 / 12)
    unsure[3] = 0.5
    filt.reset()
    assert {int(filt.update(unsure)[0]) for _ in range(50)} == {0}  # never confident enough to name the knee


def test_sigterm_saves_a_checkpoint_and_the_bundle(tmp_path):
    import signal
    import time

    proc = subprocess.Popen(
        [sys.executable, "-m", "impaired_loco.train.cli", "train", "--no-progress", "--name", "term", "--num-envs", "8",
         "--iterations", "100000", "--checkpoint-interval", "100000", "--log-dir", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    events = tmp_path / "term"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(events.glob("events.out.tfevents*")):
        time.sleep(0.2)
    time.sleep(3.0)  # a few iterations, none of them a checkpoint
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, out[-2000:]
    assert "interrupted at iteration" in out
    assert (events / "latest.pt").is_file()
    policy_bundle.PolicyBundle.load(events / "bundle")


def test_status_head_fit_learns_a_separable_problem_and_reports_held_out_accuracy():
    from impaired_loco.train import status_head
    from impaired_loco.train.networks import NUM_STATUS_CLASSES

    gen = torch.Generator().manual_seed(0)
    centers = torch.randn(NUM_STATUS_CLASSES, 128, generator=gen) * 3.0
    labels = torch.arange(NUM_STATUS_CLASSES).repeat(200)
    feats = centers[labels] + torch.randn(len(labels), 128, generator=gen)
    env_index = torch.arange(len(labels)) % 50
    head = torch.nn.Linear(128, NUM_STATUS_CLASSES)
    cfg = status_head.StatusHeadConfig(epochs=30, batch_size=512)
    report = status_head.fit(head, feats, labels, env_index, num_envs=50, cfg=cfg)
    assert report["samples_held_out"] == len(labels) // 5  # 10 of the 50 envs held out
    assert report["held_out_mean_accuracy_after"] > 0.95 > report["held_out_mean_accuracy_before"]
    assert len(report["held_out_accuracy_after"]) == NUM_STATUS_CLASSES


def train_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """`python -m impaired_loco.train.cli ARGS`, required to succeed."""
    done = subprocess.run([sys.executable, "-m", "impaired_loco.train.cli", *args], capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, done.stderr[-2000:]
    return done


def smoke_checkpoint(log_dir, name: str):
    """The latest.pt of a `train --smoke` run."""
    train_cli("train", "--smoke", "--no-progress", "--name", name, "--log-dir", str(log_dir))
    return log_dir / name / "latest.pt"


def test_calibrated_checkpoint_changes_only_the_diagnosis(tmp_path):
    """calibrate-status refits the status head only: the exported policy acts and estimates z_hat exactly as
    before, the metadata carries the report and the configuration the run trained with."""
    ckpt, calibrated = smoke_checkpoint(tmp_path, "cal"), tmp_path / "calibrated.pt"
    cal = train_cli("calibrate-status", str(ckpt), str(calibrated), "--num-envs", "8", "--steps", "60", "--no-progress")
    assert "held-out status accuracy" in cal.stdout
    for src, out in ((ckpt, tmp_path / "before"), (calibrated, tmp_path / "after")):
        train_cli("export", str(src), str(out), timeout=120)
    before = policy_bundle.PolicyBundle.load(tmp_path / "before")
    after = policy_bundle.PolicyBundle.load(tmp_path / "after")
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(16, obs_mod.OBS_DIM)).astype(np.float32)
    history = rng.normal(size=(16, obs_mod.HISTORY_LENGTH, obs_mod.OBS_DIM)).astype(np.float32)
    a, b = before.act(obs, history), after.act(obs, history)
    np.testing.assert_array_equal(a.action, b.action)
    np.testing.assert_array_equal(a.latent, b.latent)
    assert not np.allclose(a.status_prob, b.status_prob)
    training = after.metadata["training"]
    assert training["status_head_calibration"]["config"]["num_envs"] == 8
    assert training["status_head_calibration"]["commit"] == export_git_commit()
    assert before.metadata["training"]["status_head_calibration"] is None
    assert training["env"]["num_envs"] == 32  # the smoke run's, not the single env export builds


def test_distilled_checkpoint_changes_only_the_student(tmp_path):
    """distill-student trains the student on its own rollouts: policy and teacher stay bit for bit, z_hat moves,
    the report travels into the bundle and a status-head calibration of the old features is dropped; export
    writes the bundle's own diagnosis filter."""
    ckpt, distilled = smoke_checkpoint(tmp_path, "dis"), tmp_path / "distilled.pt"
    dis = train_cli("distill-student", str(ckpt), str(distilled), "--iterations", "3", "--num-envs", "8",
                    "--warmup-iterations", "1", "--final-lr-fraction", "0.1", "--elliptic-cone-share", "0.25",
                    "--adaptive-faults", "0.8", "--no-progress")
    assert "action match" in dis.stdout
    before, after = (torch.load(p, map_location="cpu", weights_only=False)["model"] for p in (ckpt, distilled))
    for name, value in before.items():
        if name.startswith("student."):
            continue
        assert torch.equal(value, after[name]), name
    assert any(not torch.equal(before[n], after[n]) for n in before if n.startswith("student.latent_head"))
    train_cli("export", str(distilled), str(tmp_path / "bundle"), "--diagnosis-filter", "0.1", "0.04", "0.5", timeout=120)
    metadata = policy_bundle.PolicyBundle.load(tmp_path / "bundle").metadata
    assert DiagnosisConfig.from_metadata(metadata) == DiagnosisConfig(tau_s=0.1, hold_s=0.04, confidence=0.5)
    training = metadata["training"]
    (report,) = training["student_distillation"]
    assert report["config"]["iterations"] == 3 and report["env_steps"] == (1 + 3) * 24 * 8
    assert report["config"]["warmup_iterations"] == 1 and report["config"]["final_lr_fraction"] == 0.1
    assert report["config"]["elliptic_cone_share"] == 0.25 and report["config"]["adaptive_faults"] == 0.8
    assert len(report["fault_error_last"]) == 25 and "RL_calf zero_torque" in report["fault_error_last"]
    assert set(report["last"]) >= {"student/kd_loss", "student/action_match", "falls_per_1000_env_steps"}
    assert training["status_head_calibration"] is None


def test_the_distillation_learning_rate_falls_linearly_to_its_final_fraction():
    from impaired_loco.train.distill import student_schedule

    def rates(final_fraction: float, iterations: int) -> list[float]:
        optimizer = torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))], lr=0.1)  # replaced by the start rate
        schedule = student_schedule(optimizer, 1e-3, final_fraction, iterations)
        seen = []
        for _ in range(iterations):
            seen.append(optimizer.param_groups[0]["lr"])
            optimizer.step()
            schedule.step()
        return seen

    falling = rates(0.05, 5)
    assert falling[0] == pytest.approx(1e-3) and falling[-1] == pytest.approx(5e-5)
    assert all(a > b for a, b in zip(falling, falling[1:]))
    assert rates(1.0, 5)[3] == pytest.approx(1e-3)
    assert rates(0.05, 1) == [pytest.approx(1e-3)]  # a single iteration keeps the start rate


def test_a_bad_distillation_setting_is_refused_with_one_line_before_anything_loads(tmp_path):
    for flag, value, words in (("--final-lr-fraction", "1.5", "final learning-rate fraction"),
                               ("--learning-rate", "0", "learning rate must be > 0"),
                               ("--iterations", "0", "iterations must be >= 1"),
                               ("--elliptic-cone-share", "-0.1", "elliptic cone share must be in [0, 1]"),
                               ("--adaptive-faults", "1.5", "adaptive fault share must be in [0, 1]"),
                               ("--num-envs", "8", "no checkpoint at")):
        done = subprocess.run([sys.executable, "-m", "impaired_loco.train.cli", "distill-student",
                               str(tmp_path / "missing.pt"), str(tmp_path / "out.pt"), flag, value],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 2 and done.stderr.startswith("error: ") and words in done.stderr, done.stderr
        assert "Traceback" not in done.stderr


def test_export_of_a_missing_checkpoint_is_one_line(tmp_path):
    done = subprocess.run([sys.executable, "-m", "impaired_loco.train.cli", "export", str(tmp_path / "missing.pt"),
                           str(tmp_path / "bundle")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr == f"error: no checkpoint at {tmp_path / 'missing.pt'}\n"


def test_condition_names_follow_the_sampler_index():
    """The report's names and the sampler's index agree for every joint and mode (and normal is 0)."""
    assert scenarios.CONDITION_NAMES[0] == "normal" and len(scenarios.CONDITION_NAMES) == scenarios.NUM_CONDITIONS
    for j, joint in enumerate(spec.JOINT_SHORT_NAMES):
        for mode, word in ((FaultMode.ZERO_TORQUE, "zero_torque"), (FaultMode.LOCKED, "locked")):
            (index,) = scenarios.condition_index(np.array([j + 1]), np.array([mode]))
            assert scenarios.CONDITION_NAMES[index] == f"{joint} {word}"


def test_the_distillation_draws_faults_from_where_the_runs_sampler_ended():
    """The student's rollouts start with the run's fault errors (a fault it fell under stays drawn more), and the
    report carries each condition's error at the end."""
    from impaired_loco.train import distill
    from impaired_loco.train import runner as runner_mod

    cfg = runner_mod.TrainConfig(name="dis", variant="fault_aware")
    cfg.env.num_envs, cfg.ppo.num_steps_per_env = 8, 4
    run = runner_mod.Runner(cfg)
    run.curriculum.level = scenarios.NUM_LEVELS - 1
    rl_calf = spec.JOINT_SHORT_NAMES.index("RL_calf") + 1
    (hard,) = scenarios.condition_index(np.array([rl_calf]), np.array([FaultMode.ZERO_TORQUE]))
    run.env.fault_sampler.error[hard] = 1.0
    report = distill.distill(run, distill.DistillConfig(iterations=1, num_steps=4, num_envs=8, warmup_iterations=0),
                             progress=False)
    assert report["fault_error_last"]["RL_calf zero_torque"] > 0.9
    assert report["fault_error_last"]["FL_calf zero_torque"] == pytest.approx(0.2)


def test_warm_start_copies_the_bundle_and_keeps_its_actions():
    from impaired_loco.train import runner as runner_mod
    from impaired_loco.train import warm_start

    cfg = runner_mod.TrainConfig(name="ws", variant="fault_aware")
    cfg.env.num_envs, cfg.ppo.num_steps_per_env = 16, 4
    run = runner_mod.Runner(cfg)
    bundle = warm_start.load_bundle_weights(run, "go1_fault_aware")
    rng = np.random.default_rng(0)
    obs, history = rng.normal(size=(3, 65)), rng.normal(size=(3, 30, 65))
    with torch.no_grad():
        action, _, _ = run.ac.deployed()(torch.as_tensor(obs, dtype=torch.float32),
                                         torch.as_tensor(history, dtype=torch.float32))
    np.testing.assert_allclose(action.numpy(), bundle.act(obs, history).action, atol=1e-5)
    report = warm_start.init_from_bundle(run, "go1_fault_aware",
                                         warm_start.WarmStartConfig(teacher_steps=4, teacher_epochs=2, critic_iterations=1),
                                         progress=False)
    assert run.curriculum.level == scenarios.NUM_LEVELS - 1 and np.isfinite(report["teacher_fit_mse"])
    assert run.ac.log_std.exp().detach().numpy() == pytest.approx(0.4)
    with torch.no_grad():  # the critic warm-up left the actor alone
        again, _, _ = run.ac.deployed()(torch.as_tensor(obs, dtype=torch.float32),
                                        torch.as_tensor(history, dtype=torch.float32))
    np.testing.assert_array_equal(again.numpy(), action.numpy())
    with pytest.raises(ValueError, match="estimator"):
        warm_start.load_bundle_weights(run, "go1_baseline")
    run.env.close()
