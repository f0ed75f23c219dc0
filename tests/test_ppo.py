"""PPO (impaired_loco/train/ppo.py): the GAE oracle and the student's update."""

import numpy as np
import torch

from impaired_loco import observation as obs_mod
from impaired_loco.train.env import PRIV_DIM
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
