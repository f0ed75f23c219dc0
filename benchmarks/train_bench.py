"""Training throughput benchmark (not a timed test): end-to-end env steps/s of the training loop next to the
bare-physics ceiling measured in the same run, time per PPO update, the wall time of the shipped runs, and
batch-1 inference of the shipped bundle with each backend (TorchScript, ONNX Runtime).

    python benchmarks/train_bench.py [--num-envs 1024] [--iterations 5]

Writes benchmarks/training.json and prints a table. Targets (issue 3): >= 12,000 env steps/s end to end and
>= 70 % of the bare-physics ceiling.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

from impaired_loco import observation as obs_mod
from impaired_loco import policy_bundle
from impaired_loco import robot_spec as spec
from impaired_loco.policy_bundle import BACKENDS, BundleError, PolicyBundle
from impaired_loco.train.runner import Runner, TrainConfig

OUT = Path(__file__).resolve().parent / "training.json"


def bare_physics(run: Runner, seconds: float) -> float:
    """Control steps/s of the rollout alone (same models, threads and substeps; no Python glue, no learning)."""
    env = run.env
    rng = np.random.default_rng(0)
    control = np.tile(spec.DEFAULT_JOINT_POS, (env.num_envs, spec.CONTROL_DECIMATION, 1))
    state = env.buf.state.copy()
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        noisy = control + rng.uniform(-0.2, 0.2, control.shape)
        env.runner.rollout(env.models, env.datas, state, noisy, nstep=spec.CONTROL_DECIMATION,
                           initial_warmstart=env._warmstart, state=env._state_out, sensordata=env._sens_out,
                           skip_checks=True)
        state[:] = env._state_out[:, -1]
        steps += env.num_envs
    return steps / (time.perf_counter() - t0)


def batch1_inference(bundle: str = "go1_fault_aware") -> dict:
    """One `PolicyBundle.act` call at batch size 1 (what the policy node runs each step), per backend."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=obs_mod.OBS_DIM)
    history = rng.normal(size=(obs_mod.HISTORY_LENGTH, obs_mod.OBS_DIM))
    result = {"bundle": bundle}
    for backend in BACKENDS:
        try:
            loaded = PolicyBundle.load(bundle, backend=backend)
        except BundleError as exc:
            result[backend] = f"unavailable: {exc}"
            continue
        for _ in range(200):
            loaded.act(obs, history)
        samples = []
        for _ in range(5000):
            t = time.perf_counter()
            loaded.act(obs, history)
            samples.append(time.perf_counter() - t)
        result[backend] = {"p50_ms": round(float(np.percentile(samples, 50) * 1e3), 4),
                           "p99_ms": round(float(np.percentile(samples, 99) * 1e3), 4)}
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--iterations", type=int, default=5, help="training iterations timed end to end")
    parser.add_argument("--physics-seconds", type=float, default=20.0)
    args = parser.parse_args()
    torch.set_num_threads(2)
    cfg = TrainConfig(name="bench", log_dir="/tmp/impaired_loco_bench", checkpoint_interval=10**9)
    cfg.env.num_envs = args.num_envs
    run = Runner(cfg)
    run.env.set_level(3)
    ceiling = bare_physics(run, args.physics_seconds)
    run.train(1, progress=False)  # warm-up
    run.timing = {k: 0.0 for k in run.timing}
    t0 = time.perf_counter()
    run.train(args.iterations, progress=False)
    wall = time.perf_counter() - t0
    samples = args.iterations * args.num_envs * cfg.ppo.num_steps_per_env
    end_to_end = samples / wall
    shipped = {}
    for meta in sorted(policy_bundle.POLICIES_DIR.glob("*/metadata.json")):
        training = json.loads(meta.read_text()).get("training", {})
        shipped[meta.parent.name] = {k: training.get(k) for k in ("wall_time_s", "env_steps", "iteration", "curriculum_level")}
    result = {
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    "python": platform.python_version(), "torch": torch.__version__},
        "num_envs": args.num_envs, "iterations_timed": args.iterations,
        "bare_physics_control_steps_per_s": round(ceiling),
        "end_to_end_env_steps_per_s": round(end_to_end),
        "fraction_of_ceiling": round(end_to_end / ceiling, 3),
        "time_split_s_per_iteration": {
            "physics": round(run.timing["physics"] / args.iterations, 3),
            "rollout_total": round(run.timing["rollout"] / args.iterations, 3),
            "ppo_and_student_update": round(run.timing["update"] / args.iterations, 3),
        },
        "batch1_inference": batch1_inference(),
        "shipped_training_runs": shipped,
        "targets": {"end_to_end_env_steps_per_s": 12000, "fraction_of_ceiling": 0.7},
    }
    OUT.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    run.env.close()


if __name__ == "__main__":
    main()
