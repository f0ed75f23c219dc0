"""The student distilled on rollouts it drives itself (DAgger; the second phase of RMA).

During PPO the student learns from states the teacher's latent led to. Deployed, the student's own latent drives
the policy: its errors take the robot to states the teacher rarely reached, where it errs more. A fine-tune showed
it (`go1_fault_aware_t5` iteration 700, training env, `full` model, 1.0 m/s command): 1.01 m/s on the teacher's
latent, 1.11 on the student's, in normal walking.

This stage rolls the deployed actor (student latent, mean action) out in the run's training environment and trains
the student alone, with the losses it has in PPO (`PPO.update_student`: L_KD and the action match against the
frozen teacher and policy, the status head's cross-entropy). Policy, teacher and critic stay bit for bit.

Two things keep the end point from being a random draw. Every env of a fresh environment starts standing at the same
instant, so the first rollouts are all start-up states (in a chain of 100-iteration runs without a warm-up, L_KD
over each run's first tenth was 13-2,000x where the run before had ended): `warmup_iterations` rollouts run before
the first update. And the learning rate falls linearly to `final_lr_fraction` of its start, so the last updates
are small and the student that is kept is not wherever a full-size step happened to leave it.
docs/history/2026-training-log.md ("The distillation, warmed up and annealed") has the measurements.

The rollouts draw their faults by the student's own difficulty (`scenarios.FaultSampler`, a fall counting as
1 m/s of error), starting from where the PPO run's sampler ended rather than from uniform: the faults the student
walks worst on, by its own latent, get more of its updates. `adaptive_faults` sets how large a share of the fault
episodes that is; the report lists each condition's error at the end, so a fault the student falls under shows.
The student's Adam starts afresh: the checkpoint's moments are those of PPO's updates on teacher-driven states.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import torch
from torch.optim.lr_scheduler import LinearLR
from tqdm import tqdm

from impaired_loco.train import scenarios
from impaired_loco.train.env import Go1MaskingEnv
from impaired_loco.train.runner import Runner


@dataclass
class DistillConfig:
    iterations: int = 400  # the shipped bundle's, from go1_fault_aware_t8 iteration 200
    num_steps: int = 24  # control steps per env and iteration, as a PPO rollout
    num_envs: int = 1024
    seed: int = 2  # not the training seed: other episodes than the ones the run trained on
    warmup_iterations: int = 4  # rollouts before the first update (96 control steps, about 1.9 s of walking)
    learning_rate: float | None = None  # None: the run's PPO student learning rate
    final_lr_fraction: float = 0.05  # of learning_rate, reached linearly at the last iteration
    elliptic_cone_share: float | None = None  # EnvConfig.elliptic_cone_share of the rollouts; None: the run's
    adaptive_faults: float | None = None  # EnvConfig.adaptive_faults of the rollouts; None: the run's

    def __post_init__(self) -> None:
        if self.iterations < 1 or self.warmup_iterations < 0:
            raise ValueError(f"iterations must be >= 1 and warm-up iterations >= 0, got {self.iterations} and "
                             f"{self.warmup_iterations}")
        if not 0.0 <= self.final_lr_fraction <= 1.0:
            raise ValueError(f"the final learning-rate fraction must be in [0, 1], got {self.final_lr_fraction}")
        if self.learning_rate is not None and self.learning_rate <= 0.0:
            raise ValueError(f"the learning rate must be > 0, got {self.learning_rate}")
        if self.elliptic_cone_share is not None and not 0.0 <= self.elliptic_cone_share <= 1.0:
            raise ValueError(f"the elliptic cone share must be in [0, 1], got {self.elliptic_cone_share}")
        if self.adaptive_faults is not None and not 0.0 <= self.adaptive_faults <= 1.0:
            raise ValueError(f"the adaptive fault share must be in [0, 1], got {self.adaptive_faults}")


@torch.no_grad()
def _rollout(run: Runner, env: Go1MaskingEnv, obs: dict, steps: int) -> tuple[dict, dict, int]:
    """`steps` control steps driven by the student; returns (the batch, the next observation, falls)."""
    ac = run.ac
    keys = ("obs", "history", "priv", "status")
    store: dict[str, list[torch.Tensor]] = {k: [] for k in keys}
    falls = 0
    for _ in range(steps):
        z_hat, _ = ac.student(ac.obs_norm(obs["history"]))
        action = ac.action_mean(obs["obs"], z_hat)
        for k in keys:
            store[k].append(obs[k])
        obs, _, _, extras = env.step(action)
        falls += int(extras["fell"].sum())
    return {k: torch.cat(v) for k, v in store.items()}, obs, falls


def student_schedule(optimizer: torch.optim.Optimizer, lr0: float, final_fraction: float,
                     iterations: int) -> LinearLR:
    """lr0 for the first iteration, falling linearly to lr0 * final_fraction for the last; step it after each."""
    for group in optimizer.param_groups:
        group["lr"] = lr0
        group.pop("initial_lr", None)  # a schedule of an earlier call would otherwise keep its start
    return LinearLR(optimizer, start_factor=1.0, end_factor=final_fraction, total_iters=max(1, iterations - 1))


def distill(run: Runner, cfg: DistillConfig, progress: bool = True) -> dict:
    """Train `run`'s student on its own rollouts in place; returns the report the bundle carries."""
    if run.ac.student is None:
        raise ValueError("this policy has no estimator: there is no student to distill")
    overrides = {k: v for k in ("elliptic_cone_share", "adaptive_faults") if (v := getattr(cfg, k)) is not None}
    env = Go1MaskingEnv(dataclasses.replace(run.cfg.env, num_envs=cfg.num_envs, seed=cfg.seed, **overrides),
                        level=run.curriculum.level)
    frozen = {n: p.detach().clone() for n, p in run.ac.named_parameters() if not n.startswith("student.")}
    lr0 = run.ppo.cfg.student_learning_rate if cfg.learning_rate is None else cfg.learning_rate
    history: list[dict] = []
    t0 = time.perf_counter()
    try:
        if env.fault_sampler is not None and run.env.fault_sampler is not None:
            env.fault_sampler.load_state_dict(run.env.fault_sampler.state_dict())
            env.restart()  # the first episodes are drawn by the run's sampler too, not by a uniform one
        obs = env.get_observations()
        for _ in range(cfg.warmup_iterations):
            _, obs, _ = _rollout(run, env, obs, cfg.num_steps)
        schedule = student_schedule(run.ppo.student_optimizer, lr0, cfg.final_lr_fraction, cfg.iterations)
        for _ in tqdm(range(cfg.iterations), disable=not progress, desc="student on its own rollouts", unit="it"):
            batch, obs, falls = _rollout(run, env, obs, cfg.num_steps)
            stats = run.ppo.update_student(batch["obs"], batch["history"], batch["priv"], batch["status"].long())
            schedule.step()
            history.append({**stats, "falls_per_1000_env_steps": 1000.0 * falls / (cfg.num_steps * cfg.num_envs)})
    finally:
        env.close()
    for name, p in run.ac.named_parameters():
        if name in frozen and not torch.equal(p, frozen[name]):
            raise RuntimeError(f"distillation moved {name}: only the student may change")
    window = max(1, len(history) // 10)

    def mean_of(rows: list[dict]) -> dict:
        return {k: round(sum(r[k] for r in rows) / len(rows), 4) for k in rows[0]}

    env_steps = (cfg.warmup_iterations + cfg.iterations) * cfg.num_steps * cfg.num_envs
    report = {"config": dataclasses.asdict(cfg), "env_steps": env_steps,
              "wall_time_s": round(time.perf_counter() - t0, 1), "first": mean_of(history[:window]),
              "last": mean_of(history[-window:])}
    if env.fault_sampler is not None:
        report["fault_error_last"] = dict(zip(scenarios.CONDITION_NAMES, env.fault_sampler.error.round(4).tolist()))
    return report
