"""Networks of the paper's framework: teacher encoder theta^T, student estimator theta^S, policy pi, critic.

The policy is shared by teacher and student: pi(o_t, z_t) in training, pi(o_t, z_hat_t) on the robot.
"""

from __future__ import annotations

import torch
from torch import nn

from impaired_loco import observation as obs_mod

NUM_STATUS_CLASSES: int = 13  # 0 = normal, k = motor index k-1 impaired


def elu() -> nn.ELU:
    """ELU in place, on the output of the layer before it (which nothing else reads): its backward then reads
    the result instead of recomputing exp of the input, a quarter of the activations' cost in a PPO update."""
    return nn.ELU(inplace=True)


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), elu()]
        in_dim = h
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class RunningNorm(nn.Module):
    """Empirical mean/std normalization whose statistics travel inside the exported module."""

    def __init__(self, dim: int, eps: float = 1e-2) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.tensor(0.0))
        self.eps = eps

    @torch.jit.ignore
    def update(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, x.shape[-1])
        batch_mean, batch_var, n = x.mean(0), x.var(0, unbiased=False), float(x.shape[0])
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean += delta * n / total
        self.var = (self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total
        self.count = total

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / torch.sqrt(self.var + self.eps)


class TeacherEncoder(nn.Module):
    """theta^T: privileged e_t -> z_t."""

    def __init__(self, priv_dim: int, latent_dim: int, hidden: tuple[int, ...] = (64, 32)) -> None:
        super().__init__()
        self.net = mlp(priv_dim, hidden, latent_dim)

    def forward(self, priv: torch.Tensor) -> torch.Tensor:
        return self.net(priv)


class StudentEstimator(nn.Module):
    """theta^S: the last H observations -> (z_hat_t, joint-status logits).

    A per-step MLP, then 1-D convolutions over time (the RMA adaptation-module shape): cheaper on a CPU
    than a flat MLP over H x OBS_DIM inputs.
    """

    def __init__(self, obs_dim: int, history_length: int, latent_dim: int) -> None:
        super().__init__()
        self.step_net = nn.Sequential(nn.Linear(obs_dim, 64), elu(), nn.Linear(64, 32), elu())
        self.conv = nn.Sequential(
            nn.Conv1d(32, 32, kernel_size=8, stride=4), elu(), nn.Conv1d(32, 32, kernel_size=5, stride=1), elu()
        )
        with torch.no_grad():
            flat = self.conv(torch.zeros(1, 32, history_length)).numel()
        self.trunk = nn.Sequential(nn.Flatten(), nn.Linear(flat, 128), elu())
        self.latent_head = nn.Linear(128, latent_dim)
        self.status_head = nn.Linear(128, NUM_STATUS_CLASSES)

    def features(self, history: torch.Tensor) -> torch.Tensor:
        """The 128-dim summary of the (normalized) history that both heads read."""
        return self.features_of_steps(self.step_net(history))

    def features_of_steps(self, steps: torch.Tensor) -> torch.Tensor:
        """`features` from the step net's outputs, (B, H, 32): training computes those once per observation
        of a rollout and gathers the windows (consecutive histories share H - 1 of their observations)."""
        return self.trunk(self.conv(steps.transpose(1, 2)))  # conv over time: (B, 32, H)

    def heads(self, feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.latent_head(feat), self.status_head(feat)

    def forward(self, history: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.heads(self.features(history))


class DeployedActor(nn.Module):
    """What a bundle ships: observation normalization, student estimator and policy in one module."""

    # Constants let TorchScript drop the branch a bundle does not have (the baseline has no student).
    __constants__ = ["has_student", "latent_dim", "num_classes"]

    def __init__(
        self, norm: RunningNorm, policy: nn.Module, student: StudentEstimator | None, latent_dim: int
    ) -> None:
        super().__init__()
        self.norm = norm
        self.policy = policy
        self.has_student = student is not None
        self.student = student if student is not None else nn.Identity()
        self.latent_dim = latent_dim
        self.num_classes = NUM_STATUS_CLASSES

    def forward(self, obs: torch.Tensor, history: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        o = self.norm(obs)
        if self.has_student:
            latent, logits = self.student(self.norm(history))
            action = self.policy(torch.cat([o, latent], dim=-1))
        else:
            latent = torch.zeros(obs.shape[0], self.latent_dim)
            logits = torch.zeros(obs.shape[0], self.num_classes)
            action = self.policy(o)
        return action, latent, logits


def default_deployed_actor(estimator: bool, latent_dim: int = 8, hidden: tuple[int, ...] = (256, 128, 64)) -> DeployedActor:
    """A randomly initialised actor of the shipped shape (plumbing tests use it before a trained one exists)."""
    obs_dim = obs_mod.OBS_DIM
    policy = mlp(obs_dim + (latent_dim if estimator else 0), hidden, 12)
    student = StudentEstimator(obs_dim, obs_mod.HISTORY_LENGTH, latent_dim) if estimator else None
    return DeployedActor(RunningNorm(obs_dim), policy, student, latent_dim if estimator else 0)
