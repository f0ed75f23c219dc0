"""The training loop: rollouts, PPO + student updates, curriculum, logging, checkpoints, export."""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from impaired_loco import observation as obs_mod
from impaired_loco.train import export, scenarios
from impaired_loco.train.env import CRITIC_EXTRA_DIM, PRIV_DIM, EnvConfig, Go1MaskingEnv
from impaired_loco.train.ppo import PPO, ActorCritic, PPOConfig, RolloutBatch

# Training variants: the paper's method and its baseline/ablations (Table I columns).
VARIANTS: dict[str, dict] = {
    "fault_aware": {"masking": True, "estimator": True, "curriculum": True},  # "Ours"
    "masking_estimator": {"masking": True, "estimator": True, "curriculum": False},
    "masking": {"masking": True, "estimator": False, "curriculum": False},
    "baseline": {"masking": False, "estimator": False, "curriculum": False},  # legged_gym-style
}


# Intra-op threads of the rollout's inference (the update keeps the caller's). Its operations are small (one row
# per env through networks of 256 units): on an idle machine two threads save at most 5 ms of a step's 10 ms of
# CPU, but on a shared one (this machine: 2 cores, load averages of 10-15) a team of two waits for whichever
# thread is descheduled: 570-760 ms per step with two, 72-82 ms with one, and ten times the CPU spinning.
ROLLOUT_THREADS: int = 1


@dataclass
class TrainConfig:
    name: str = "go1_fault_aware"
    variant: str = "fault_aware"
    iterations: int = 3000
    seed: int = 0
    checkpoint_interval: int = 50
    log_dir: str = "runs"
    # Reward per second, averaged over the level, needed to add the next joint type (Algorithm 1).
    curriculum_thresholds: tuple[float, ...] = (1.4, 1.2, 1.1)
    curriculum_min_iterations: int = 100
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)


class Runner:
    def __init__(self, cfg: TrainConfig) -> None:
        if cfg.variant not in VARIANTS:
            raise ValueError(f"unknown variant '{cfg.variant}'; valid: {', '.join(VARIANTS)}")
        variant = VARIANTS[cfg.variant]
        cfg.env.masking = variant["masking"]
        cfg.env.seed = cfg.seed
        cfg.ppo.estimator = variant["estimator"]
        self.cfg = cfg
        torch.manual_seed(cfg.seed)
        self.curriculum = scenarios.Curriculum(cfg.curriculum_thresholds, min_iterations=cfg.curriculum_min_iterations)
        start_level = 0 if variant["curriculum"] else scenarios.NUM_LEVELS - 1
        self.curriculum.level = start_level
        self.env = Go1MaskingEnv(cfg.env, level=start_level)
        self.ac = ActorCritic(cfg.ppo, obs_mod.OBS_DIM, PRIV_DIM, obs_mod.OBS_DIM + CRITIC_EXTRA_DIM, self.env.num_actions)
        self.ppo = PPO(self.ac, cfg.ppo)
        self.run_dir = Path(cfg.log_dir) / cfg.name
        self.iteration = 0
        self.total_steps = 0
        self.wall_time = 0.0
        self.timing = {"rollout": 0.0, "physics": 0.0, "update": 0.0}
        # The code each training segment ran: (first iteration, commit), one entry per start or resume.
        self.code_commits: list[dict] = []
        # How the run was initialized from a bundle (warm_start.py), None when it started from scratch.
        self.warm_start: dict | None = None
        # The report of the last status-head calibration (status_head.py), None until one ran.
        self.status_head_calibration: dict | None = None
        # The reports of the distillations of the student on its own rollouts since the last PPO update (distill.py).
        self.student_distillation: list[dict] = []
        self._episode_return = np.zeros(self.env.num_envs)
        self._episode_len = np.zeros(self.env.num_envs)
        self._finished_returns: list[float] = []
        self._finished_falls: list[float] = []
        self._last_fall_rate: float | None = None

    # ------------------------------------------------------------------ checkpoints
    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(
            {
                "model": self.ac.state_dict(),
                "optimizer": self.ppo.optimizer.state_dict(),
                "student_optimizer": self.ppo.student_optimizer.state_dict() if self.ppo.student_optimizer else None,
                "learning_rate": self.ppo.learning_rate,
                "iteration": self.iteration,
                "total_steps": self.total_steps,
                "wall_time": self.wall_time,
                "curriculum": self.curriculum.state_dict(),
                "code_commits": self.code_commits,
                "status_head_calibration": self.status_head_calibration,
                "student_distillation": self.student_distillation,
                "warm_start": self.warm_start,
                "config": config_dict(self.cfg),
                "torch_rng": torch.get_rng_state(),
                "env_rng": self.env.rng.bit_generator.state,
                "fault_sampler": self.env.fault_sampler.state_dict() if self.env.fault_sampler else None,
            },
            path,
        )

    def load(self, path: Path) -> None:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
        try:
            self.ac.load_state_dict(ckpt["model"])
        except RuntimeError as err:  # a checkpoint of other network shapes (an older privileged observation)
            raise ValueError(f"{path} does not fit this code's networks (privileged observation {PRIV_DIM}, "
                             f"critic {obs_mod.OBS_DIM + CRITIC_EXTRA_DIM} inputs): fine-tune its bundle with "
                             f"--init-from instead of --resume. {str(err).splitlines()[0]}") from None
        self.ppo.optimizer.load_state_dict(ckpt["optimizer"])
        if self.ppo.student_optimizer and ckpt["student_optimizer"]:
            self.ppo.student_optimizer.load_state_dict(ckpt["student_optimizer"])
        self.ppo.learning_rate = ckpt["learning_rate"]
        self.load_progress(ckpt)
        self.env.set_level(self.curriculum.level)
        torch.set_rng_state(ckpt["torch_rng"])
        self.env.rng.bit_generator.state = ckpt["env_rng"]

    def load_progress(self, ckpt: dict) -> None:
        """A checkpoint's counters, curriculum, provenance records and fault sampler (not weights, optimizers or
        RNG states): what a resume and the post-training commands (export, calibration, distillation) share."""
        self.iteration, self.total_steps, self.wall_time = ckpt["iteration"], ckpt["total_steps"], ckpt["wall_time"]
        self.curriculum.load_state_dict(ckpt["curriculum"])
        self.code_commits = list(ckpt.get("code_commits", []))
        self.status_head_calibration = ckpt.get("status_head_calibration")
        self.student_distillation = list(ckpt.get("student_distillation") or [])
        self.warm_start = ckpt.get("warm_start")
        if self.env.fault_sampler and ckpt.get("fault_sampler"):  # older checkpoints start it afresh
            self.env.fault_sampler.load_state_dict(ckpt["fault_sampler"])

    def export(self, out_dir: Path, description: str | None = None,
               diagnosis_filter: dict[str, float] | None = None) -> Path:
        """Write the bundle; its commit is the code of the latest training segment, not whatever is checked out now."""
        return export.export_bundle(
            self.ac.deployed(), out_dir, name=self.cfg.name,
            command_ranges=[list(r) for r in self.cfg.env.command_ranges],
            training={**config_dict(self.cfg), "iteration": self.iteration, "env_steps": self.total_steps,
                      "wall_time_s": round(self.wall_time, 1), "curriculum_level": self.curriculum.level,
                      "code_commits": self.code_commits, "status_head_calibration": self.status_head_calibration,
                      "student_distillation": self.student_distillation, "warm_start": self.warm_start},
            description=description or f"Go1 velocity policy, variant '{self.cfg.variant}'",
            commit=self.code_commits[-1]["commit"] if self.code_commits else "unknown",
            diagnosis_filter=diagnosis_filter,
        )

    # ------------------------------------------------------------------ loop
    def rollout(self) -> tuple[RolloutBatch, torch.Tensor, dict]:
        """One rollout of num_steps_per_env steps of every env, the policy acting with one intra-op thread."""
        threads = torch.get_num_threads()
        torch.set_num_threads(ROLLOUT_THREADS)
        try:
            return self._rollout()
        finally:
            torch.set_num_threads(threads)

    @torch.no_grad()
    def _rollout(self) -> tuple[RolloutBatch, torch.Tensor, dict]:
        env, ac, T = self.env, self.ac, self.cfg.ppo.num_steps_per_env
        obs = env.get_observations()
        keys = ("obs", "priv", "critic", "status")
        store = {k: [] for k in keys + ("actions", "log_prob", "action_mean", "values", "rewards", "dones")}
        tape = _HistoryTape(obs["history"], T)
        logs: dict[str, list[float]] = {}
        physics = 0.0
        for t in range(T):
            if t > 0:
                tape.push(t, obs["obs"], obs["history"], store["dones"][-1].numpy())
            dist = ac.distribution(obs["obs"], obs["priv"])
            action = dist.sample()
            value = ac.value(obs["critic"])
            for k in keys:
                store[k].append(obs[k])
            store["actions"].append(action)
            store["log_prob"].append(dist.log_prob(action).sum(-1))
            store["action_mean"].append(dist.mean)
            store["values"].append(value)
            t0 = time.perf_counter()
            obs, reward, done, extras = env.step(action)
            physics += time.perf_counter() - t0
            # Time-outs are not failures: bootstrap with the value of the state that was cut off.
            reward = reward + self.cfg.ppo.gamma * value * extras["time_outs"].float()
            store["rewards"].append(reward)
            store["dones"].append(done)
            for k, v in extras["log"].items():
                logs.setdefault(k, []).append(v)
            self._track_episodes(reward.numpy(), done.numpy(), extras["fell"])
        last_value = ac.value(obs["critic"])
        batch = RolloutBatch(frames=tape.frames, windows=tape.windows, **{k: torch.stack(v) for k, v in store.items()})
        self.timing["physics"] += physics
        return batch, last_value, {k: float(np.mean(v)) for k, v in logs.items()}

    def _track_episodes(self, reward: np.ndarray, done: np.ndarray, fell: np.ndarray) -> None:
        self._episode_return += reward
        self._episode_len += 1
        for i in np.flatnonzero(done):
            self._finished_returns.append(self._episode_return[i] / (self._episode_len[i] * self.env.dt))
            self._finished_falls.append(float(fell[i]))
        self._episode_return[done] = 0.0
        self._episode_len[done] = 0

    def train(self, iterations: int, progress: bool = True) -> dict[str, float]:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "config.json").write_text(json.dumps(config_dict(self.cfg), indent=2))
        end = self.iteration + iterations
        self.code_commits.append({"iteration": self.iteration, "commit": export.git_commit()})
        self.status_head_calibration = None  # joint training moves the head again
        self.student_distillation = []  # and the student
        # The writer comes last before the try: its event file tells a supervisor (and the SIGTERM test) that an
        # interrupt from now on saves; created first, it left the git calls above as a window that did not.
        writer = SummaryWriter(str(self.run_dir))
        bar = tqdm(total=iterations, disable=not progress, desc=self.cfg.name, unit="it")
        try:
            stats = self._train_loop(end, writer, bar)
        except KeyboardInterrupt:
            # Ctrl-C or SIGTERM: keep what was learned since the last checkpoint.
            self.save(self.run_dir / "latest.pt")
            self.export(self.run_dir / "bundle")
            tqdm.write(f"interrupted at iteration {self.iteration}: saved {self.run_dir / 'latest.pt'} and the bundle")
            raise
        finally:
            bar.close()
            writer.close()
        return stats

    def _train_loop(self, end: int, writer: SummaryWriter, bar: tqdm) -> dict[str, float]:
        stats: dict[str, float] = {}
        steps_per_iter = self.env.num_envs * self.cfg.ppo.num_steps_per_env
        while self.iteration < end:
            t0 = time.perf_counter()
            batch, last_value, reward_logs = self.rollout()
            t1 = time.perf_counter()
            stats = self.ppo.update(batch, last_value)
            self.ac.obs_norm.update(batch.obs)
            self.ac.critic_norm.update(batch.critic)
            t2 = time.perf_counter()
            self.timing["rollout"] += t1 - t0
            self.timing["update"] += t2 - t1
            self.wall_time += t2 - t0
            self.iteration += 1
            self.total_steps += steps_per_iter
            mean_reward_per_s = float(batch.rewards.mean()) / self.env.dt
            level = self.curriculum.level
            if VARIANTS[self.cfg.variant]["curriculum"] and self.curriculum.update(mean_reward_per_s):
                self.env.set_level(self.curriculum.level)
                tqdm.write(f"[curriculum] iteration {self.iteration}: level {level} -> {self.curriculum.level} "
                           f"(average reward {mean_reward_per_s:.3f}/s passed {self.cfg.curriculum_thresholds[level]})")
            stats.update(reward_logs)
            stats["reward/mean_per_s"] = mean_reward_per_s
            stats["curriculum/level"] = self.curriculum.level
            stats["curriculum/average"] = self.curriculum.average
            stats["curriculum/threshold"] = (
                self.cfg.curriculum_thresholds[self.curriculum.level]
                if self.curriculum.level < len(self.cfg.curriculum_thresholds) else float("nan")
            )
            if self._finished_returns:
                stats["episode/return_per_s"] = float(np.mean(self._finished_returns))
                stats["episode/fall_rate"] = float(np.mean(self._finished_falls))
                self._finished_returns, self._finished_falls = [], []
            if self.env.fault_sampler:
                error = self.env.fault_sampler.error
                stats["faults/error_normal"] = float(error[0])
                stats["faults/error_mean"] = float(error[1:].mean())
                stats["faults/error_max"] = float(error[1:].max())
            stats["perf/steps_per_s"] = steps_per_iter / (t2 - t0)
            stats["perf/rollout_s"] = t1 - t0
            stats["perf/update_s"] = t2 - t1
            for k, v in stats.items():
                writer.add_scalar(k, v, self.iteration)
            bar.update(1)
            # The fall rate of the episodes that ended this iteration; until one has ended there is none to show
            # (a smoke run's few short iterations end none), and the last one stays shown until the next.
            fall_rate = stats.get("episode/fall_rate", self._last_fall_rate)
            self._last_fall_rate = fall_rate
            bar.set_postfix(rew=f"{mean_reward_per_s:.2f}", lvl=self.curriculum.level,
                            sps=f"{stats['perf/steps_per_s']:.0f}",
                            **({} if fall_rate is None else {"fall": f"{fall_rate:.2f}"}))
            if self.iteration % self.cfg.checkpoint_interval == 0 or self.iteration == end:
                self.save(self.run_dir / "latest.pt")
                self.save(self.run_dir / f"model_{self.iteration}.pt")
                self.export(self.run_dir / "bundle")
        return stats


class _HistoryTape:
    """A rollout's histories kept as the observations they hold (RolloutBatch.frames, .windows): step t's history
    of an env is the H observations ending at its o_t, or, since a reset at step s, o_s repeated before o_s..o_t
    (the observation pipeline starts a fresh history as copies of its first observation). Each step checks that
    against the env's own history for the envs just reset and a few others, so that a change of how histories
    are kept fails loudly instead of training the student on other histories than the robot sees."""

    CHECKED_ENVS = 32

    def __init__(self, history: torch.Tensor, num_steps: int) -> None:
        n, h, d = history.shape
        self.frames = torch.empty(n, h + num_steps - 1, d, dtype=history.dtype)
        self.frames[:, :h] = history
        self.windows = torch.empty(num_steps, n, h, dtype=torch.int64)
        self._rows = torch.arange(n)[:, None] * self.frames.shape[1]  # each env's first row in frames
        self._slots = torch.arange(h)[None, :]
        self._fresh_from = torch.zeros(n, 1, dtype=torch.int64)  # the frame of the last reset's first observation
        self.windows[0] = self._rows + self._slots

    def push(self, t: int, obs: torch.Tensor, history: torch.Tensor, reset: np.ndarray) -> None:
        """Step t's observation and history, `reset`: the envs reset at the end of step t - 1."""
        h = history.shape[1]
        self.frames[:, h - 1 + t] = obs
        self._fresh_from[torch.from_numpy(reset)] = h - 1 + t
        self.windows[t] = self._rows + torch.maximum(self._slots + t, self._fresh_from)
        n = len(reset)  # the envs reset, and a few spread over the batch that move on each step
        spread = (np.arange(self.CHECKED_ENVS) * max(1, n // self.CHECKED_ENVS) + t) % n
        check = np.union1d(np.flatnonzero(reset), spread)
        rows = self.frames.reshape(-1, self.frames.shape[-1])[self.windows[t, check]]
        if not torch.equal(rows, history[check]):
            raise RuntimeError("the observation pipeline's histories no longer follow the rollout's tape "
                               "(runner._HistoryTape): the student would train on other histories than it sees")


def config_dict(cfg: TrainConfig) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def config_from_dict(d: dict) -> TrainConfig:
    """The inverse of config_dict (lists back to the tuples the dataclasses declare)."""

    def build(cls: type, values: dict) -> object:
        kwargs = {}
        for f in dataclasses.fields(cls):
            if f.name in values:
                v = values[f.name]
                kwargs[f.name] = tuple(tuple(x) if isinstance(x, list) else x for x in v) if isinstance(v, list) else v
        return cls(**kwargs)

    top = {k: v for k, v in d.items() if k not in ("env", "ppo")}
    cfg = build(TrainConfig, top)
    cfg.env = build(EnvConfig, d.get("env", {}))
    cfg.ppo = build(PPOConfig, d.get("ppo", {}))
    return cfg
