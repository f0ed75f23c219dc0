"""Warm start from a bundle (impaired_loco/train/warm_start.py)."""

import numpy as np
import pytest
import torch

from impaired_loco.train import scenarios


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
