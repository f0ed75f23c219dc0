"""Training throughput benchmark (not a timed test): end-to-end env steps/s of the training loop next to the
ceiling of its own physics, where the time goes, the wall time of the shipped runs and of a from-scratch run at
this rate, and batch-1 inference of the shipped bundle with each backend (TorchScript, ONNX Runtime).

    python benchmarks/train_bench.py [--num-envs 1024] [--iterations 3] [--repeats 3] [--num-epochs 5]

The ceiling is the training rollout's own physics: the time spent inside MuJoCo's rollout (`env.physics_s`)
during the very iterations timed end to end, with the training's models, randomization, terrain, contacts and
resets; what is left is the loop around it (env glue: observation, rewards, resets; inference and storage; the
PPO and student update). The machine is shared: the load average before and after each repeat is recorded, and
the figures are the median repeat; beside the wall times, the process's CPU seconds per iteration (physics: MuJoCo's
threads), which other processes stretch less. Then a few iterations of the distillation stage (a rollout the
student drives and its update), and the recipe's training stages' wall time at these rates. Writes
benchmarks/training.json and prints it. Target (issue 24): end to end >= 80 % of the ceiling.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from impaired_loco import observation as obs_mod
from impaired_loco import policy_bundle
from impaired_loco.policy_bundle import BACKENDS, BundleError, PolicyBundle
from impaired_loco.train.distill import _rollout as distill_rollout
from impaired_loco.train.runner import Runner, TrainConfig

OUT = Path(__file__).resolve().parent / "training.json"
RECIPE = Path(__file__).resolve().parents[1] / "recipes" / "go1_fault_aware.yaml"


def timed_repeat(run: Runner, iterations: int) -> dict:
    """`iterations` training iterations: wall time and its split, the rollout's physics among them."""
    run.timing = {k: 0.0 for k in run.timing}
    run.env.physics_s = run.env.physics_cpu_s = 0.0
    load_before = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    run.train(iterations, progress=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    samples = iterations * run.env.num_envs * run.cfg.ppo.num_steps_per_env
    physics = run.env.physics_s
    return {
        "wall_s": round(wall, 2), "env_steps": samples,
        "end_to_end_env_steps_per_s": round(samples / wall),
        "physics_ceiling_env_steps_per_s": round(samples / physics),
        "fraction_of_ceiling": round(physics / wall, 3),
        "split_s_per_iteration": {
            "physics": round(physics / iterations, 3),
            "env_glue": round((run.timing["physics"] - physics) / iterations, 3),
            "inference_and_storage": round((run.timing["rollout"] - run.timing["physics"]) / iterations, 3),
            "ppo_and_student_update": round(run.timing["update"] / iterations, 3),
            "other": round((wall - run.timing["rollout"] - run.timing["update"]) / iterations, 3),
        },
        # CPU seconds of this process (all its threads): what the loop costs, which the other processes on a
        # shared machine stretch less than its wall time; physics is MuJoCo's threads inside the rollout.
        "cpu_s_per_iteration": {"total": round(cpu / iterations, 3),
                                "physics": round(run.env.physics_cpu_s / iterations, 3),
                                "rest": round((cpu - run.env.physics_cpu_s) / iterations, 3)},
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }


def cpu_identity() -> dict:
    """The host's CPU model and clock: sessions land on different hosts of one machine kind, and the same code
    ran 25 % slower per iteration on one than on another at the same load, so runs compare only on one host."""
    info = {}
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "cpu MHz") and key.strip() not in info:
                info[key.strip()] = value.strip()
    return {"cpu_model": info.get("model name", "unknown"), "cpu_mhz": float(info.get("cpu MHz", "nan"))}


def timed_distillation(run: Runner, iterations: int) -> dict:
    """`iterations` iterations of the distillation stage (distill.py): a rollout the student drives, then its
    update on the rollout's histories, on the run's env (the stage builds one of its own, as large)."""
    env, steps = run.env, run.cfg.ppo.num_steps_per_env
    obs = env.get_observations()
    env.physics_s = 0.0
    t0 = time.perf_counter()
    for _ in range(iterations):
        batch, obs, _ = distill_rollout(run, env, obs, steps)
        run.ppo.update_student(batch["obs"], batch["history"], batch["priv"], batch["status"].long())
    wall = time.perf_counter() - t0
    return {"s_per_iteration": round(wall / iterations, 3),
            "physics_s_per_iteration": round(env.physics_s / iterations, 3)}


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


def recipe_estimate(recipe: Path, ppo_s: float, distill_s: float, env_build_s: float) -> dict:
    """Hours of the recipe's training stages at the measured rates (num_envs as measured): PPO iterations, and
    for each PPO candidate the distillation's iterations and warm-up rollouts (counted as iterations), one env
    build each. The
    selection, export and evaluation stages are evaluations, not timed here."""
    stages = {s["name"]: s for s in yaml.safe_load(recipe.read_text())["stages"]}
    ppo = next(s for s in stages.values() if s["kind"] == "train")
    dist = next((s for s in stages.values() if s["kind"] == "distill"), None)
    out = {"recipe": recipe.name, f"{ppo['name']} ({ppo['iterations']} PPO iterations)":
           round((ppo["iterations"] * ppo_s + env_build_s) / 3600, 2)}
    if dist is not None:  # one distillation per PPO candidate
        n = dist.get("warmup_iterations", 0) + dist["iterations"]
        runs = len(ppo.get("candidates", [ppo["iterations"]]))
        out[f"{dist['name']} ({runs} candidates x ({dist['iterations']} iterations + "
            f"{dist.get('warmup_iterations', 0)} warm-up))"] = round(runs * (n * distill_s + env_build_s) / 3600, 2)
    out["training stages"] = round(sum(v for v in out.values() if isinstance(v, float)), 2)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--iterations", type=int, default=3, help="training iterations per timed repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--level", type=int, default=3, help="curriculum level (3: every fault, as most of a run)")
    parser.add_argument("--num-epochs", type=int, help="PPO epochs per update (default: PPOConfig's)")
    parser.add_argument("--no-inference", action="store_true", help="skip the batch-1 inference timing")
    parser.add_argument("--recipe", type=Path, default=RECIPE, help="the recipe whose wall time is estimated")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    torch.set_num_threads(2)
    cfg = TrainConfig(name="bench", log_dir="/tmp/impaired_loco_bench", checkpoint_interval=10**9)
    cfg.env.num_envs = args.num_envs
    if args.num_epochs:
        cfg.ppo.num_epochs = args.num_epochs
    t0 = time.perf_counter()
    run = Runner(cfg)
    env_build_s = time.perf_counter() - t0
    run.env.set_level(args.level)
    run.train(1, progress=False)  # warm-up
    repeats = [timed_repeat(run, args.iterations) for _ in range(args.repeats)]
    median = sorted(repeats, key=lambda r: r["end_to_end_env_steps_per_s"])[len(repeats) // 2]
    distillation = timed_distillation(run, args.iterations)
    shipped = {}
    for meta in sorted(policy_bundle.POLICIES_DIR.glob("*/metadata.json")):
        training = json.loads(meta.read_text()).get("training", {})
        shipped[meta.parent.name] = {k: training.get(k) for k in ("wall_time_s", "env_steps", "iteration", "curriculum_level")}
    steps_per_iteration = args.num_envs * cfg.ppo.num_steps_per_env
    result = {
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    **cpu_identity(), "python": platform.python_version(), "torch": torch.__version__,
                    "nice": os.nice(0), "note": "shared with other agents' work: see load_average_1min",
                    # libgomp's waiting threads spin unless this says PASSIVE: on this machine under load the
                    # update's 2-thread team ran 10x slower spinning (see the commit of this line).
                    "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", "unset")},
        "num_envs": args.num_envs, "iterations_per_repeat": args.iterations, "curriculum_level": args.level,
        "ppo": {"num_epochs": cfg.ppo.num_epochs, "num_minibatches": cfg.ppo.num_minibatches,
                "num_steps_per_env": cfg.ppo.num_steps_per_env, "student_fraction": cfg.ppo.student_fraction},
        "env": {k: getattr(cfg.env, k) for k in ("terrain_share", "full_contact_share", "elliptic_cone_share",
                                                  "model_variant")},
        **{k: median[k] for k in ("end_to_end_env_steps_per_s", "physics_ceiling_env_steps_per_s",
                                  "fraction_of_ceiling", "split_s_per_iteration", "load_average_1min")},
        "cpu_s_per_iteration": median["cpu_s_per_iteration"],
        "repeats": repeats,
        "distillation": {**distillation, "load_average_1min": round(os.getloadavg()[0], 2)},
        "env_build_s": round(env_build_s, 1),
        "from_scratch_estimate_h": recipe_estimate(
            args.recipe, steps_per_iteration / median["end_to_end_env_steps_per_s"], distillation["s_per_iteration"],
            env_build_s),
        "shipped_training_runs": shipped,
        "targets": {"fraction_of_ceiling": 0.8},
    }
    if not args.no_inference:
        result["batch1_inference"] = batch1_inference()
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    run.env.close()


if __name__ == "__main__":
    main()
