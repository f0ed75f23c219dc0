"""Start a training run from a shipped policy bundle instead of from scratch (fine-tuning without a checkpoint).

A bundle carries what the robot runs (observation normalization, student estimator, policy), not what PPO
needs besides: the teacher encoder, the critic and the action noise. `init_from_bundle` rebuilds those so that
the first PPO iterations do not wreck the policy:

1. the bundle's normalization, policy and student weights are copied into the run's ActorCritic;
2. the teacher is fitted by regression to the student's own latent, z = theta^T(e_t) ~ z_hat(history), on
   rollouts of the deployed actor in the run's environment: the policy keeps seeing the latent distribution
   it was trained on, now from the privileged side (the original teacher was what the student imitated);
3. the action noise starts at `init_std` (a trained policy's, not PPO's 1.0 from scratch);
4. the critic is trained alone for `critic_iterations` PPO iterations (actor, teacher and noise frozen), so the
   advantages of the first real update are not noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from impaired_loco import policy_bundle
from impaired_loco.train import scenarios
from impaired_loco.train.runner import Runner


@dataclass(frozen=True)
class WarmStartConfig:
    teacher_steps: int = 150  # control steps of rollouts (x num_envs samples) for the teacher fit
    teacher_epochs: int = 30
    init_std: float = 0.4
    critic_iterations: int = 30


def load_bundle_weights(run: Runner, bundle: str | Path) -> policy_bundle.PolicyBundle:
    """Copy the bundle's normalization, policy and student into `run.ac`; the bundle must match the run's shape."""
    loaded = policy_bundle.PolicyBundle.load(bundle)
    deployed = torch.jit.load(str(loaded.path / policy_bundle.ACTOR_FILE), map_location="cpu").state_dict()
    if loaded.has_estimator != (run.ac.student is not None):
        raise ValueError(f"bundle {loaded.name} {'has' if loaded.has_estimator else 'has no'} estimator, "
                         f"but variant '{run.cfg.variant}' {'needs' if run.ac.student is not None else 'has none'}")
    targets = {"norm": run.ac.obs_norm, "policy": run.ac.policy}
    if run.ac.student is not None:
        targets["student"] = run.ac.student
    for prefix, module in targets.items():
        part = {k[len(prefix) + 1:]: v for k, v in deployed.items() if k.startswith(prefix + ".")}
        module.load_state_dict(part)
    return loaded


@torch.no_grad()
def _collect_latents(run: Runner, steps: int, progress: bool) -> tuple[torch.Tensor, torch.Tensor]:
    env, actor = run.env, run.ac.deployed()
    privs, latents = [], []
    obs = env.get_observations()
    for _ in tqdm(range(steps), disable=not progress, desc="warm start: teacher targets", unit="step"):
        action, latent, _ = actor(obs["obs"], obs["history"])
        privs.append(obs["priv"])
        latents.append(latent)
        obs, _, _, _ = env.step(action)
    return torch.cat(privs), torch.cat(latents)


def fit_teacher(run: Runner, cfg: WarmStartConfig, progress: bool = True) -> float:
    """Regress the teacher onto the student's latent; returns the final mean squared error per sample."""
    priv, target = _collect_latents(run, cfg.teacher_steps, progress)
    teacher = run.ac.teacher
    opt = torch.optim.Adam(teacher.parameters(), lr=1e-3)
    loss = torch.tensor(math.nan)
    for _ in range(cfg.teacher_epochs):
        for idx in torch.randperm(len(priv)).split(4096):
            loss = F.mse_loss(teacher(priv[idx]), target[idx], reduction="none").sum(-1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return float(loss.detach())


def warm_up_critic(run: Runner, iterations: int, progress: bool = True) -> float:
    """PPO iterations that update only the critic; returns the last value loss."""
    value_loss = math.nan
    for _ in tqdm(range(iterations), disable=not progress, desc="warm start: critic", unit="it"):
        batch, last_value, _ = run.rollout()
        value_loss = run.ppo.update_critic(batch, last_value)
        run.ac.critic_norm.update(batch.critic)
    return value_loss


def init_from_bundle(run: Runner, bundle: str | Path, cfg: WarmStartConfig = WarmStartConfig(),
                     progress: bool = True) -> dict:
    """Prepare a fresh `run` to fine-tune `bundle` (see the module docstring); returns a report for the metadata."""
    loaded = load_bundle_weights(run, bundle)
    run.curriculum.level = scenarios.NUM_LEVELS - 1  # the bundle already passed the curriculum
    run.env.set_level(run.curriculum.level)
    run.env.restart()
    teacher_mse = fit_teacher(run, cfg, progress) if run.ac.teacher is not None else None
    with torch.no_grad():
        run.ac.log_std.fill_(float(np.log(cfg.init_std)))
    value_loss = warm_up_critic(run, cfg.critic_iterations, progress)
    return {"bundle": loaded.name, "bundle_commit": loaded.metadata.get("commit"),
            "bundle_iteration": loaded.metadata.get("training", {}).get("iteration"),
            "teacher_fit_mse": None if teacher_mse is None else round(teacher_mse, 5),
            "critic_warmup_value_loss": round(value_loss, 5), "config": cfg.__dict__}
