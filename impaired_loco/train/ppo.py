"""PPO with the paper's teacher-student joint status estimator.

The teacher encoder theta^T (privileged e_t -> z_t) and the policy pi(o_t, z_t) are trained together by PPO;
the critic sees the observation plus privileged state (asymmetric actor-critic, never deployed). The student
theta^S (last 30 observations -> z_hat_t) is trained on the same rollouts with the paper's
L_KD = ||z_hat_t - z_t||^2, plus a cross-entropy head that names the impaired joint (13 classes).

Written here rather than taken from rsl-rl-lib: rsl-rl's Distillation clones actions, not the paper's latent
L2, and its models do not take a privileged encoder whose output feeds the actor; the PPO maths follow
rsl-rl (clipped surrogate, clipped value loss, adaptive learning rate on the KL).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from impaired_loco import observation as obs_mod
from impaired_loco.train.networks import DeployedActor, RunningNorm, StudentEstimator, TeacherEncoder, mlp


@dataclass
class PPOConfig:
    num_steps_per_env: int = 24
    num_epochs: int = 5
    num_minibatches: int = 4
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    learning_rate: float = 1e-3
    desired_kl: float = 0.01
    entropy_coef: float = 0.01
    value_loss_coef: float = 1.0
    max_grad_norm: float = 1.0
    init_std: float = 1.0
    actor_hidden: tuple[int, ...] = (256, 128, 64)
    critic_hidden: tuple[int, ...] = (256, 128, 64)
    latent_dim: int = 8
    estimator: bool = True
    student_learning_rate: float = 1e-3
    student_fraction: float = 0.5  # share of each rollout the student trains on per iteration
    student_batch: int = 4096
    status_loss_coef: float = 0.1
    # ||pi(o, z_hat) - pi(o, z)||^2 on top of L_KD: latent errors weighted by what they do to the actions. With
    # L_KD alone the deployed actor ran 0.07-0.08 m/s faster than on the teacher's latent under calf faults.
    action_match_coef: float = 1.0


class ActorCritic(nn.Module):
    def __init__(self, cfg: PPOConfig, obs_dim: int, priv_dim: int, critic_dim: int, num_actions: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.obs_norm = RunningNorm(obs_dim)
        self.critic_norm = RunningNorm(critic_dim)
        latent = cfg.latent_dim if cfg.estimator else 0
        self.teacher = TeacherEncoder(priv_dim, cfg.latent_dim) if cfg.estimator else None
        self.policy = mlp(obs_dim + latent, cfg.actor_hidden, num_actions)
        self.critic = mlp(critic_dim, cfg.critic_hidden, 1)
        self.log_std = nn.Parameter(torch.full((num_actions,), float(torch.log(torch.tensor(cfg.init_std)))))
        self.student = StudentEstimator(obs_dim, obs_mod.HISTORY_LENGTH, cfg.latent_dim) if cfg.estimator else None

    def latent(self, priv: torch.Tensor) -> torch.Tensor | None:
        return self.teacher(priv) if self.teacher is not None else None

    def action_mean(self, obs: torch.Tensor, latent: torch.Tensor | None) -> torch.Tensor:
        o = self.obs_norm(obs)
        return self.policy(o if latent is None else torch.cat([o, latent], dim=-1))

    def distribution(self, obs: torch.Tensor, priv: torch.Tensor) -> torch.distributions.Normal:
        mean = self.action_mean(obs, self.latent(priv))
        # No argument validation: its checks on every rollout step and minibatch cost about 2 % of an iteration.
        return torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean), validate_args=False)

    def value(self, critic_obs: torch.Tensor) -> torch.Tensor:
        return self.critic(self.critic_norm(critic_obs)).squeeze(-1)

    def deployed(self) -> DeployedActor:
        """The student + policy module a bundle ships (mean action, no sampling)."""
        return DeployedActor(self.obs_norm, self.policy, self.student, self.cfg.latent_dim if self.cfg.estimator else 0)


@dataclass
class RolloutBatch:
    obs: torch.Tensor  # (T, N, D)
    priv: torch.Tensor
    critic: torch.Tensor
    # The histories, (T, N, H, D), as the observations they hold: consecutive histories of an env share H - 1 of
    # them, so the rollout keeps each once, (N, H + T - 1, D) oldest first, and where each history entry is.
    frames: torch.Tensor
    windows: torch.Tensor  # (T, N, H) int64: the row of frames.reshape(-1, D) of each history entry
    status: torch.Tensor  # (T, N)
    actions: torch.Tensor
    log_prob: torch.Tensor  # (T, N)
    action_mean: torch.Tensor  # (T, N, A), for the analytic KL
    values: torch.Tensor
    rewards: torch.Tensor
    dones: torch.Tensor

    def history(self) -> torch.Tensor:
        """The histories the policy saw, (T, N, H, D)."""
        return self.frames.reshape(-1, self.frames.shape[-1])[self.windows]


def compute_gae(
    rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor, last_value: torch.Tensor, gamma: float, lam: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalized advantage estimation over (T, N); returns (returns, advantages)."""
    advantages = torch.zeros_like(rewards)
    gae = torch.zeros_like(last_value)
    for t in reversed(range(rewards.shape[0])):
        next_value = last_value if t == rewards.shape[0] - 1 else values[t + 1]
        not_done = 1.0 - dones[t].float()
        delta = rewards[t] + gamma * next_value * not_done - values[t]
        gae = delta + gamma * lam * not_done * gae
        advantages[t] = gae
    return advantages + values, advantages


class PPO:
    def __init__(self, ac: ActorCritic, cfg: PPOConfig) -> None:
        self.ac = ac
        self.cfg = cfg
        rl_params = [p for n, p in ac.named_parameters() if not n.startswith("student.")]
        self.optimizer = torch.optim.Adam(rl_params, lr=cfg.learning_rate)
        self.student_optimizer = (
            torch.optim.Adam(ac.student.parameters(), lr=cfg.student_learning_rate) if ac.student is not None else None
        )
        self.learning_rate = cfg.learning_rate

    def update(self, batch: RolloutBatch, last_value: torch.Tensor) -> dict[str, float]:
        cfg, ac = self.cfg, self.ac
        returns, advantages = compute_gae(batch.rewards, batch.values, batch.dones, last_value, cfg.gamma, cfg.lam)
        flat = lambda x: x.reshape(-1, *x.shape[2:])  # noqa: E731
        obs, priv, critic, actions = flat(batch.obs), flat(batch.priv), flat(batch.critic), flat(batch.actions)
        old_log_prob, old_values, old_mean = flat(batch.log_prob), flat(batch.values), flat(batch.action_mean)
        old_std = ac.log_std.detach().exp().clone()
        returns, advantages = flat(returns), flat(advantages)
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        n = obs.shape[0]
        mb = n // cfg.num_minibatches
        stats = {"loss/surrogate": 0.0, "loss/value": 0.0, "loss/entropy": 0.0, "policy/kl": 0.0}
        updates = 0
        for _ in range(cfg.num_epochs):
            perm = torch.randperm(n)
            for k in range(cfg.num_minibatches):
                idx = perm[k * mb : (k + 1) * mb]
                dist = ac.distribution(obs[idx], priv[idx])
                log_prob = dist.log_prob(actions[idx]).sum(-1)
                entropy = dist.entropy().sum(-1).mean()
                with torch.no_grad():
                    # Analytic KL(old || new) of the diagonal Gaussians, as rsl-rl computes it.
                    new_std = dist.stddev
                    kl = (
                        torch.log(new_std / old_std)
                        + (old_std**2 + (old_mean[idx] - dist.mean) ** 2) / (2.0 * new_std**2)
                        - 0.5
                    ).sum(-1).mean()
                ratio = torch.exp(log_prob - old_log_prob[idx])
                surrogate = -torch.min(
                    ratio * advantages[idx], torch.clamp(ratio, 1 - cfg.clip_param, 1 + cfg.clip_param) * advantages[idx]
                ).mean()
                value = ac.value(critic[idx])
                clipped = old_values[idx] + (value - old_values[idx]).clamp(-cfg.clip_param, cfg.clip_param)
                value_loss = torch.max((value - returns[idx]) ** 2, (clipped - returns[idx]) ** 2).mean()
                loss = surrogate + cfg.value_loss_coef * value_loss - cfg.entropy_coef * entropy
                self.optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(self.optimizer.param_groups[0]["params"], cfg.max_grad_norm)
                self.optimizer.step()
                self._adapt_learning_rate(kl.item())
                stats["loss/surrogate"] += surrogate.item()
                stats["loss/value"] += value_loss.item()
                stats["loss/entropy"] += entropy.item()
                stats["policy/kl"] += kl.item()
                updates += 1
        stats = {k: v / updates for k, v in stats.items()}
        stats["policy/learning_rate"] = self.learning_rate
        stats["policy/action_std"] = ac.log_std.detach().exp().mean().item()
        if ac.student is not None:
            stats.update(self._train_student(obs, priv, flat(batch.status),
                                             *_window_features(ac, batch.frames, flat(batch.windows))))
            self.optimizer.zero_grad()  # as before the student stopped leaving any: no gradients outlive the update
        return stats

    def update_critic(self, batch: RolloutBatch, last_value: torch.Tensor) -> float:
        """Value-function epochs only (actor, teacher and noise untouched); returns the mean value loss."""
        cfg, ac = self.cfg, self.ac
        returns, _ = compute_gae(batch.rewards, batch.values, batch.dones, last_value, cfg.gamma, cfg.lam)
        critic, returns = batch.critic.reshape(-1, batch.critic.shape[-1]), returns.reshape(-1)
        n, total, updates = critic.shape[0], 0.0, 0
        mb = n // cfg.num_minibatches
        for _ in range(cfg.num_epochs):
            perm = torch.randperm(n)
            for k in range(cfg.num_minibatches):
                idx = perm[k * mb : (k + 1) * mb]
                value_loss = ((ac.value(critic[idx]) - returns[idx]) ** 2).mean()
                self.optimizer.zero_grad()
                (cfg.value_loss_coef * value_loss).backward()
                nn.utils.clip_grad_norm_(self.optimizer.param_groups[0]["params"], cfg.max_grad_norm)
                self.optimizer.step()
                total += value_loss.item()
                updates += 1
        return total / updates

    def _adapt_learning_rate(self, kl: float) -> None:
        if kl > 2.0 * self.cfg.desired_kl:
            self.learning_rate = max(1e-5, self.learning_rate / 1.5)
        elif 0.0 < kl < 0.5 * self.cfg.desired_kl:
            self.learning_rate = min(1e-2, self.learning_rate * 1.5)
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate

    def update_student(self, obs: torch.Tensor, history: torch.Tensor, priv: torch.Tensor,
                       status: torch.Tensor) -> dict[str, float]:
        """L_KD = ||z_hat - z||^2 against the (just updated, frozen) teacher, the action match and the status
        head's CE, on histories (B, H, D). Only the student's weights move: the policy is read, not trained, here."""
        student, norm = self.ac.student, self.ac.obs_norm
        return self._train_student(obs, priv, status, history.shape[0],
                                   lambda idx: student.features(norm(history[idx])))

    def _train_student(self, obs: torch.Tensor, priv: torch.Tensor, status: torch.Tensor, n: int,
                       features: Callable[[torch.Tensor], torch.Tensor]) -> dict[str, float]:
        """update_student's epoch over a share of n samples; `features(idx)` gives the student's features of them."""
        ac, cfg = self.ac, self.cfg
        idx_all = torch.randperm(n)[: int(n * cfg.student_fraction)]
        kd_total, act_total, ce_total, correct, seen = 0.0, 0.0, 0.0, 0, 0
        # The action match differentiates through the policy to z_hat only: its own weight gradients, which the
        # student's optimizer would not use and PPO must not see, are not computed at all.
        policy_params = [p for p in ac.policy.parameters() if p.requires_grad]
        for p in policy_params:
            p.requires_grad_(False)
        try:
            for start in range(0, len(idx_all), cfg.student_batch):
                idx = idx_all[start : start + cfg.student_batch]
                with torch.no_grad():
                    target = ac.teacher(priv[idx])
                    target_action = ac.action_mean(obs[idx], target)
                z_hat, logits = ac.student.heads(features(idx))
                kd = F.mse_loss(z_hat, target, reduction="none").sum(-1).mean()
                act = F.mse_loss(ac.action_mean(obs[idx], z_hat), target_action, reduction="none").sum(-1).mean()
                ce = F.cross_entropy(logits, status[idx])
                loss = kd + cfg.action_match_coef * act + cfg.status_loss_coef * ce
                self.student_optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(ac.student.parameters(), cfg.max_grad_norm)
                self.student_optimizer.step()
                kd_total += kd.item() * len(idx)
                act_total += act.item() * len(idx)
                ce_total += ce.item() * len(idx)
                correct += int((logits.argmax(-1) == status[idx]).sum())
                seen += len(idx)
        finally:
            for p in policy_params:
                p.requires_grad_(True)
        return {"student/kd_loss": kd_total / seen, "student/action_match": act_total / seen,
                "student/status_ce": ce_total / seen, "student/status_accuracy": correct / seen}


def _window_features(ac: ActorCritic, frames: torch.Tensor,
                     windows: torch.Tensor) -> tuple[int, Callable[[torch.Tensor], torch.Tensor]]:
    """(n, features(idx)) of the student on histories given as rows of frames: the step net runs once on each
    observation a minibatch's histories hold (about a third of the H per history a (B, H, D) batch costs, as
    consecutive histories overlap), then the windows are gathered. The same function as on the histories: the
    observation normalization is frozen during the update, and each history entry gets its row's output."""
    rows = ac.obs_norm(frames.reshape(-1, frames.shape[-1]))
    student = ac.student

    def features(idx: torch.Tensor) -> torch.Tensor:
        used, where = torch.unique(windows[idx], return_inverse=True)
        return student.features_of_steps(student.step_net(rows[used])[where])

    return windows.shape[0], features
