"""Calibration of the estimator's joint-status head on rollouts of the deployed actor.

During PPO the student's status head learns from rollouts driven by the teacher with exploration noise
(action std about 0.5). That noise shakes every healthy joint, so a joint locked where it stood is obvious
there; under the deployed, deterministic policy a healthy hip abduction moves only about 0.02 rad, the
sensor noise is 0.01 rad, and the jointly trained head calls the four locked hips "normal". The student's
features still tell them apart (a linear probe on them separates them), so this stage refits only the
13-way head, a linear layer, on what the robot will see: the deployed actor (student latent, mean action)
walking in the training environment, with every fault starting while walking and a locked joint jammed
where it is. The trunk and the latent head are untouched, so z_hat and every action stay bit for bit the same.

Samples: every `sample_every`-th control step of every env; steps in the first `settle_s` after an onset
are left out (what happened cannot be known yet); classes weighted to equal total weight. Envs are split
into fit and held-out sets; the report gives the held-out accuracy per class before and after.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from impaired_loco.train import scenarios
from impaired_loco.train.env import EnvConfig, Go1MaskingEnv
from impaired_loco.train.networks import NUM_STATUS_CLASSES, DeployedActor


@dataclass
class StatusHeadConfig:
    num_envs: int = 256
    steps: int = 1500  # control steps of collection (30 s at 50 Hz)
    sample_every: int = 5
    settle_s: float = 0.5
    held_out_fraction: float = 0.2
    epochs: int = 100
    batch_size: int = 4096
    learning_rate: float = 3e-3
    seed: int = 1


def collection_env_config(train_env: EnvConfig, cfg: StatusHeadConfig) -> EnvConfig:
    """The training environment, with every fault starting while walking (a locked joint then stays where it is)."""
    return dataclasses.replace(train_env, num_envs=cfg.num_envs, seed=cfg.seed, p_onset_at_reset=0.0)


@torch.no_grad()
def collect(actor: DeployedActor, env: Go1MaskingEnv, cfg: StatusHeadConfig,
            progress: bool = True) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Roll the deployed actor out; returns (student features (S, 128), true status (S,), env index (S,))."""
    settle = int(round(cfg.settle_s / env.dt))
    feats, labels, envs = [], [], []
    obs = env.get_observations()
    for t in tqdm(range(cfg.steps), disable=not progress, desc="status head: rollouts", unit="step"):
        action, _, _ = actor(obs["obs"], obs["history"])
        if t % cfg.sample_every == 0:
            b = env.buf
            since_onset = b.episode_step - b.onset_step
            known = (b.mask == 0) | (since_onset >= settle)
            idx = torch.from_numpy(np.flatnonzero(known))
            feats.append(actor.student.features(actor.norm(obs["history"][idx])))
            labels.append(obs["status"][idx])
            envs.append(idx)
        obs, _, _, _ = env.step(action)
    return torch.cat(feats), torch.cat(labels).long(), torch.cat(envs)


def per_class_accuracy(logits: torch.Tensor, labels: torch.Tensor) -> list[float | None]:
    pred = logits.argmax(-1)
    return [float((pred[labels == c] == c).float().mean()) if (labels == c).any() else None
            for c in range(NUM_STATUS_CLASSES)]


def fit(head: torch.nn.Linear, feats: torch.Tensor, labels: torch.Tensor, env_index: torch.Tensor,
        num_envs: int, cfg: StatusHeadConfig) -> dict:
    """Refit `head` in place on the fit envs; returns held-out accuracies before and after."""
    gen = torch.Generator().manual_seed(cfg.seed)
    held_out_envs = torch.randperm(num_envs, generator=gen)[: int(num_envs * cfg.held_out_fraction)]
    held = torch.isin(env_index, held_out_envs)
    x_fit, y_fit, x_held, y_held = feats[~held], labels[~held], feats[held], labels[held]
    counts = torch.bincount(y_fit, minlength=NUM_STATUS_CLASSES).float()
    weight = torch.where(counts > 0, counts.sum() / (NUM_STATUS_CLASSES * counts.clamp(min=1)), torch.zeros_like(counts))
    with torch.no_grad():
        before = per_class_accuracy(head(x_held), y_held)
    opt = torch.optim.Adam(head.parameters(), lr=cfg.learning_rate)
    for _ in range(cfg.epochs):
        perm = torch.randperm(len(y_fit), generator=gen)
        for start in range(0, len(perm), cfg.batch_size):
            idx = perm[start : start + cfg.batch_size]
            loss = F.cross_entropy(head(x_fit[idx]), y_fit[idx], weight=weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        after = per_class_accuracy(head(x_held), y_held)
    return {
        "samples_fit": len(y_fit), "samples_held_out": len(y_held),
        "held_out_accuracy_before": before, "held_out_accuracy_after": after,
        "held_out_mean_accuracy_before": _mean(before), "held_out_mean_accuracy_after": _mean(after),
    }


def _mean(values: list[float | None]) -> float:
    return round(float(np.mean([v for v in values if v is not None])), 4)


def calibrate(actor: DeployedActor, train_env: EnvConfig, cfg: StatusHeadConfig, progress: bool = True) -> dict:
    """Collect with `actor` in the training environment, refit `actor.student.status_head`; returns the report."""
    if not actor.has_student:
        raise ValueError("this policy has no estimator: there is no status head to calibrate")
    env = Go1MaskingEnv(collection_env_config(train_env, cfg), level=scenarios.NUM_LEVELS - 1)
    try:
        feats, labels, env_index = collect(actor, env, cfg, progress)
    finally:
        env.close()
    report = fit(actor.student.status_head, feats, labels, env_index, cfg.num_envs, cfg)
    return {"config": dataclasses.asdict(cfg), **report}
