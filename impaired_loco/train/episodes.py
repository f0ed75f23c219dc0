"""Batched evaluation episodes: one pinned scenario, command and dynamics per env, the bundle as on the robot.

`run_episodes` steps every episode of an `EpisodeSet` together in one `Go1MaskingEnv` (nominal dynamics unless
pinned) with the bundle's estimator and policy (`policy_bundle`, never the teacher), and the diagnosis filter the
policy node runs (`impaired_loco.diagnosis`). It returns the traces the metrics read: trunk velocity
(vx, vy, yaw rate), falls, the true and the reported joint status at every control step.

After a fall the env restarts that episode, so its later steps show a robot standing up again with the fault
not yet re-injected: the metrics below count every step after a fall as a wrong diagnosis (never as correct,
never as normal walking the estimator got right), the true status stays the episode's plan (`planned_status`:
the restart's fault-free start is not this episode's, and adds no normal walking), and the velocity is 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm import tqdm

from impaired_loco import policy_bundle
from impaired_loco.diagnosis import DiagnosisConfig, DiagnosisFilter
from impaired_loco.faults import FaultMode
from impaired_loco.train.env import NUM_MASK_CLASSES, Go1MaskingEnv, nominal_env_config

_STEPS_RUN = [0]  # env steps run_episodes stepped in this process (a recipe's stage records its share)

EVAL_FRICTION: tuple[float, float] = (0.4, 1.0)
CORRECT_FOR_S: float = 0.25  # a diagnosis counts from the first time it holds this long
SETTLE_S: float = 1.0  # start-up from standstill, left out of false-alarm counts


@dataclass
class EpisodeSet:
    """Per-episode arrays (length N). onset/end: control step, -1 = never. dynamics: `pin_dynamics` arguments."""

    label: list[str]
    mask: np.ndarray
    mode: np.ndarray
    onset: np.ndarray
    end: np.ndarray
    command: np.ndarray  # (N, 3)
    dynamics: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.label)

    @staticmethod
    def concat(sets: list["EpisodeSet"]) -> "EpisodeSet":
        keys = sorted({k for s in sets for k in s.dynamics})
        dyn = {k: np.concatenate([s.dynamics.get(k, np.full(len(s), np.nan)) for s in sets]) for k in keys}
        return EpisodeSet(
            label=[x for s in sets for x in s.label], mask=np.concatenate([s.mask for s in sets]),
            mode=np.concatenate([s.mode for s in sets]), onset=np.concatenate([s.onset for s in sets]),
            end=np.concatenate([s.end for s in sets]), command=np.concatenate([s.command for s in sets]),
            dynamics=dyn,
        )


def episodes(label: str, count: int, mask: int = 0, mode: int = FaultMode.NORMAL, onset: int = -1, end: int = -1,
             command: tuple[float, float, float] = (1.0, 0.0, 0.0), **dynamics: float) -> EpisodeSet:
    """`count` identical episode specifications."""
    return EpisodeSet(
        label=[label] * count, mask=np.full(count, mask), mode=np.full(count, int(mode)),
        onset=np.full(count, onset if mask else -1), end=np.full(count, end if mask else -1),
        command=np.tile(np.asarray(command, dtype=np.float64), (count, 1)),
        dynamics={k: np.full(count, float(v)) for k, v in dynamics.items()},
    )


@dataclass
class Traces:
    dt: float
    velocity: np.ndarray  # (T, N, 3): vx, vy (trunk frame), yaw rate; 0 after a fall
    fall_step: np.ndarray  # (N,) the control step whose physics the robot fell in, -1 = never
    truth: np.ndarray  # (T, N) true status class at each step (0 normal, k = motor k-1); after a fall the plan
    reported: np.ndarray  # (T, N) the filtered diagnosis the robot publishes
    raw: np.ndarray  # (T, N) the status head's per-step argmax, before the filter
    has_estimator: bool

    @property
    def fallen(self) -> np.ndarray:
        """(N,) bool: the episode had a fall."""
        return self.fall_step >= 0

    def upright(self) -> np.ndarray:
        """(T, N) bool: the step's diagnosis was made before the episode's fall (a fall's own step still counts)."""
        t = np.arange(len(self.truth))[:, None]
        return (self.fall_step[None, :] < 0) | (t <= self.fall_step[None, :])

    def correct(self) -> np.ndarray:
        """(T, N) bool: the published diagnosis names the true status and the robot has not fallen."""
        return (self.reported == self.truth) & self.upright()

    def select(self, idx: np.ndarray) -> "Traces":
        """The traces of the episodes `idx` only."""
        return Traces(self.dt, self.velocity[:, idx], self.fall_step[idx], self.truth[:, idx], self.reported[:, idx],
                      self.raw[:, idx], self.has_estimator)


def planned_status(spec: EpisodeSet, steps: int) -> np.ndarray:
    """(steps, N) the status each episode's scenario gives step t: its joint from the onset (a fault at the
    onset step is in force in that step) to before its end, else normal."""
    t = np.arange(steps)[:, None]
    impaired = (spec.onset >= 0) & (t >= spec.onset) & ((spec.end < 0) | (t < spec.end))
    return np.where(impaired, spec.mask, 0)


def run_episodes(bundle: policy_bundle.PolicyBundle, spec: EpisodeSet, variant: str, seed: int, episode_s: float,
                 progress: bool = True, desc: str = "", **env_overrides: object) -> Traces:
    """`env_overrides`: EnvConfig fields on top of the nominal evaluation config (e.g. noise off)."""
    n = len(spec)
    cfg = nominal_env_config(**{**dict(num_envs=n, seed=seed, episode_length_s=episode_s + 1.0,
                                       friction_range=EVAL_FRICTION, model_variant=variant), **env_overrides})
    env = Go1MaskingEnv(cfg)
    try:
        env.fixed_scenarios = (spec.mask, spec.mode, spec.onset, spec.end)
        env.fixed_command = spec.command
        env.restart()
        env.pin_dynamics(**spec.dynamics)
        steps = int(round(episode_s / env.dt))
        diagnosis = DiagnosisFilter(NUM_MASK_CLASSES, n, DiagnosisConfig.from_metadata(bundle.metadata), env.dt)
        velocity = np.zeros((steps, n, 3))
        truth = np.zeros((steps, n), dtype=np.int64)
        reported = np.zeros((steps, n), dtype=np.int64)
        raw = np.zeros((steps, n), dtype=np.int64)
        plan = planned_status(spec, steps)
        fallen = np.zeros(n, dtype=bool)
        fall_step = np.full(n, -1, dtype=np.int64)
        obs = env.get_observations()
        for t in tqdm(range(steps), disable=not progress, desc=desc or bundle.name, unit="step"):
            out = bundle.act(obs["obs"].numpy(), obs["history"].numpy())
            truth[t] = np.where(fallen, plan[t], env.buf.mask)  # after a fall: the restart is not this episode
            reported[t] = diagnosis.update(out.status_prob)
            raw[t] = np.argmax(out.status_prob, axis=1)
            obs, _, _, extras = env.step(torch.as_tensor(out.action, dtype=torch.float32))
            fall_step[extras["fell"] & ~fallen] = t
            fallen |= extras["fell"]
            v = np.concatenate([env.buf.sensordata[:, env.ids.sensor["trunk_linvel"]][:, :2],
                                env.buf.sensordata[:, env.ids.sensor["imu_gyro"]][:, 2:3]], axis=1)
            velocity[t] = np.where(fallen[:, None], 0.0, v)  # a fallen robot stands still for the rest
    finally:
        env.close()
    _STEPS_RUN[0] += steps * n
    return Traces(env.dt, velocity, fall_step, truth, reported, raw, bundle.has_estimator)


def env_steps_run() -> int:
    """Env steps `run_episodes` has stepped in this process so far."""
    return _STEPS_RUN[0]


def first_held(hit: np.ndarray, start: int, hold: int) -> int | None:
    """First step >= start from which `hit` (T,) is True for `hold` consecutive steps, else None."""
    run = 0
    for t in range(start, len(hit)):
        run = run + 1 if hit[t] else 0
        if run >= hold:
            return t - hold + 1
    return None


def detection_latency(tr: Traces, i: int, onset: int) -> float:
    """s from onset to the first CORRECT_FOR_S of correct diagnosis of episode i (inf: never, or only after a
    fall)."""
    if onset >= len(tr.truth):
        return np.inf
    hold = int(round(CORRECT_FOR_S / tr.dt))
    t = first_held((tr.reported[:, i] == tr.truth[onset, i]) & tr.upright()[:, i], onset, hold)
    return np.inf if t is None else (t - onset) * tr.dt


def recovery_time(tr: Traces, i: int, onset: int, end: int) -> float:
    """s from a fault's end to the first CORRECT_FOR_S of `normal` diagnosis (inf: never).

    A fault not diagnosed (CORRECT_FOR_S of correct diagnosis) between its onset and its end was never recovered
    from either: the `normal` the estimator kept reporting is no recovery, and would otherwise read as 0 s."""
    hold = int(round(CORRECT_FOR_S / tr.dt))
    if not detection_latency(tr, i, onset) <= (end - hold - onset) * tr.dt:
        return np.inf
    t = first_held((tr.reported[:, i] == 0) & tr.upright()[:, i], end, hold)
    return np.inf if t is None else (t - end) * tr.dt


def false_alarm_steps(tr: Traces) -> tuple[int, int]:
    """(wrong steps, steps) while no joint is impaired, after the start-up. Wrong: naming a joint, or any step
    after the episode's fall (a fallen robot is not normal walking the estimator got right)."""
    settle = int(round(SETTLE_S / tr.dt))
    normal = tr.truth[settle:] == 0
    wrong = (tr.reported[settle:] != 0) | ~tr.upright()[settle:]
    return int((normal & wrong).sum()), int(normal.sum())


def percentile(values: list[float], q: float) -> float:
    """Percentile where undetected (inf) episodes count as the slowest (no interpolation towards inf)."""
    return float(np.percentile(np.asarray(values, dtype=np.float64), q, method="higher")) if values else float("nan")
