"""The training loop's speedups compute what the plain code did: the rollout's history tape gives the env's own
histories, the student trained on windows of it equals the student trained on the histories, in-place ELUs give
the gradients of out-of-place ones (issue 24, item 5: faster without changing what is learned)."""

import copy

import pytest
import torch
from torch import nn

from impaired_loco import observation as obs_mod
from impaired_loco.train.env import CRITIC_EXTRA_DIM, PRIV_DIM
from impaired_loco.train.networks import mlp
from impaired_loco.train.ppo import PPO, ActorCritic, PPOConfig, RolloutBatch, _window_features
from impaired_loco.train.runner import Runner, TrainConfig, _HistoryTape

H, D = obs_mod.HISTORY_LENGTH, obs_mod.OBS_DIM


def _tape_windows(n: int, steps: int, dones: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Random frames and the windows the runner's tape builds for them, histories as the pipeline keeps them."""
    frames = torch.randn(n, H + steps - 1, D)
    history = frames[:, :H].clone()
    tape = _HistoryTape(history, steps)
    tape.frames.copy_(frames)
    for t in range(1, steps):
        obs = frames[:, H - 1 + t]
        history = torch.cat([history[:, 1:], obs[:, None]], dim=1)
        history[dones[t - 1]] = obs[dones[t - 1], None]  # a fresh history: copies of its first observation
        tape.push(t, obs, history, dones[t - 1].numpy())
    return tape.frames, tape.windows


@pytest.fixture(scope="module")
def small_runner(tmp_path_factory):
    cfg = TrainConfig(name="speed", log_dir=str(tmp_path_factory.mktemp("runs")), checkpoint_interval=10**9)
    cfg.env.num_envs = 12
    cfg.env.episode_length_s = 0.3  # 15 steps: every rollout of 24 crosses resets (time-outs, some falls)
    cfg.ppo.num_steps_per_env = 24
    return Runner(cfg)


def test_the_rollouts_tape_gives_the_histories_the_env_observed(small_runner):
    env, seen = small_runner.env, []
    step = env.step

    def recording_step(action):
        seen.append(env.get_observations()["history"])
        return step(action)

    env.step = recording_step
    try:
        batch, _, _ = small_runner.rollout()
    finally:
        del env.step
    assert batch.dones.any(), "the rollout should cross resets"
    assert torch.equal(batch.history(), torch.stack(seen))
    assert torch.equal(batch.history()[:, :, -1], batch.obs)


def test_the_tape_refuses_a_history_it_does_not_hold():
    tape = _HistoryTape(torch.randn(4, H, D), 3)
    history = torch.cat([tape.frames[:, 1:H], torch.randn(4, 1, D)], dim=1)
    history[2, 0] += 1.0  # one entry that is no observation of the tape
    with pytest.raises(RuntimeError, match="histories no longer follow"):
        tape.push(1, history[:, -1], history, torch.zeros(4, dtype=torch.bool).numpy())


def test_the_student_trained_on_windows_equals_the_student_trained_on_histories():
    torch.manual_seed(0)
    n, steps = 64, 24
    dones = torch.rand(steps, n) < 0.05
    frames, windows = _tape_windows(n, steps, dones)
    history = frames.reshape(-1, D)[windows].reshape(-1, H, D)
    cfg = PPOConfig(student_batch=512)
    ac = ActorCritic(cfg, D, PRIV_DIM, D + CRITIC_EXTRA_DIM, 12)
    ac.obs_norm.update(frames)
    obs, priv, status = history[:, -1], torch.randn(n * steps, PRIV_DIM), torch.randint(0, 13, (n * steps,))
    plain, windowed = PPO(ac, cfg), PPO(copy.deepcopy(ac), cfg)
    for _ in range(3):
        torch.manual_seed(1)
        a = plain.update_student(obs, history, priv, status)
        torch.manual_seed(1)
        b = windowed._train_student(obs, priv, status, *_window_features(windowed.ac, frames, windows.reshape(-1, H)))
        for k in a:
            assert a[k] == pytest.approx(b[k], rel=1e-5, abs=1e-7), k
    for (name, p), q in zip(plain.ac.named_parameters(), windowed.ac.parameters()):
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6, msg=name)
        assert (p.grad is None) == (not name.startswith("student.")), name


def test_a_ppo_update_of_a_rollout_batch_trains_the_student_on_its_histories():
    torch.manual_seed(0)
    n, steps = 32, 24
    dones = torch.rand(steps, n) < 0.05
    frames, windows = _tape_windows(n, steps, dones)
    history = frames.reshape(-1, D)[windows]
    r = lambda *s: torch.randn(*s)  # noqa: E731
    batch = RolloutBatch(obs=history[:, :, -1], priv=r(steps, n, PRIV_DIM), critic=r(steps, n, D + CRITIC_EXTRA_DIM),
                         frames=frames, windows=windows, status=torch.randint(0, 13, (steps, n)),
                         actions=r(steps, n, 12),
                         log_prob=r(steps, n) - 15.0, action_mean=0.1 * r(steps, n, 12), values=r(steps, n),
                         rewards=0.01 * r(steps, n), dones=dones)
    assert torch.equal(batch.history(), history)
    last_value = r(n)
    cfg = PPOConfig(student_batch=256)
    ppo = PPO(ActorCritic(cfg, D, PRIV_DIM, D + CRITIC_EXTRA_DIM, 12), cfg)
    reference = PPO(copy.deepcopy(ppo.ac), cfg)
    windowed = reference._train_student
    flat_history = history.reshape(-1, H, D)

    def on_histories(obs, priv, status, count, features):  # the student's features of the histories themselves
        ac = reference.ac
        return windowed(obs, priv, status, count, lambda idx: ac.student.features(ac.obs_norm(flat_history[idx])))

    reference._train_student = on_histories
    torch.manual_seed(2)
    stats = ppo.update(batch, last_value)
    torch.manual_seed(2)
    expected = reference.update(batch, last_value)
    for k in expected:
        assert stats[k] == pytest.approx(expected[k], rel=1e-5, abs=1e-7), k
    for (name, p), q in zip(ppo.ac.named_parameters(), reference.ac.parameters()):
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6, msg=name)


def test_in_place_elus_give_the_gradients_of_out_of_place_ones():
    torch.manual_seed(0)
    net = mlp(20, (64, 32), 4)
    plain = copy.deepcopy(net)
    for i, layer in enumerate(plain):
        if isinstance(layer, nn.ELU):
            plain[i] = nn.ELU()
    assert any(isinstance(m, nn.ELU) and m.inplace for m in net)
    x = torch.randn(256, 20)
    net(x).square().sum().backward()
    plain(x).square().sum().backward()
    for p, q in zip(net.parameters(), plain.parameters()):
        torch.testing.assert_close(p.grad, q.grad, rtol=1e-5, atol=1e-6)
