"""Command line for training: `python -m impaired_loco.train.cli train --help` (or `make train ARGS=...`)."""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

import numpy as np
import torch

from impaired_loco import policy_bundle
from impaired_loco.train import export
from impaired_loco.train import runner as runner_mod
from impaired_loco.train import distill, status_head, warm_start

DEFAULT_NAME = "go1_fault_aware"


def fresh_smoke_name(log_dir: Path) -> str:
    """smoke_<UTC time>, with a count appended where a smoke run of the same second has that folder."""
    stamp = time.strftime("smoke_%Y%m%d_%H%M%S", time.gmtime())
    name, k = stamp, 1
    while (log_dir / name).exists():
        name, k = f"{stamp}_{k}", k + 1
    return name


def _train_config(args: argparse.Namespace) -> runner_mod.TrainConfig:
    # A smoke run without --name gets a fresh folder of its own: never runs/go1_fault_aware/, never an earlier smoke's.
    name = args.name or (fresh_smoke_name(Path(args.log_dir)) if args.smoke else DEFAULT_NAME)
    cfg = runner_mod.TrainConfig(name=name, variant=args.variant, iterations=args.iterations, seed=args.seed,
                                 checkpoint_interval=args.checkpoint_interval, log_dir=str(args.log_dir))
    cfg.env.num_envs = args.num_envs
    if args.smoke:
        cfg.env.num_envs = min(args.num_envs, 32)
        cfg.ppo.num_steps_per_env = 8
        cfg.iterations = min(args.iterations, 3)
        cfg.checkpoint_interval = 1
    if args.thresholds:
        cfg.curriculum_thresholds = tuple(args.thresholds)
    return cfg


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def cmd_train(args: argparse.Namespace) -> int:
    cfg = _train_config(args)
    torch.set_num_threads(2)
    if args.smoke and not args.resume and (Path(cfg.log_dir) / cfg.name).exists():
        print(f"error: {Path(cfg.log_dir) / cfg.name} exists: a smoke run starts in a fresh folder (--resume continues "
              f"it; without --name each smoke run gets its own)", file=sys.stderr)
        return 2
    run = runner_mod.Runner(cfg)
    latest = run.run_dir / "latest.pt"
    if args.resume:
        if not latest.is_file():
            print(f"error: --resume given but no checkpoint at {latest}", file=sys.stderr)
            return 2
        try:
            run.load(latest)
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        print(f"resumed {latest} at iteration {run.iteration}, curriculum level {run.curriculum.level}")
    elif args.init_from:
        try:
            run.warm_start = warm_start.init_from_bundle(run, args.init_from, progress=not args.no_progress)
        except (ValueError, policy_bundle.BundleError) as exc:
            print(f"error: --init-from {args.init_from}: {exc}", file=sys.stderr)
            return 2
        print(f"initialized from bundle {args.init_from}: {run.warm_start}")
    remaining = cfg.iterations - run.iteration
    if remaining <= 0:
        print(f"nothing to do: run is at iteration {run.iteration} of {cfg.iterations}")
        return 0
    # SIGTERM (e.g. from a job scheduler) saves a checkpoint like Ctrl-C does.
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        stats = run.train(remaining, progress=not args.no_progress)
    except KeyboardInterrupt:
        return 130
    bundle = run.export(run.run_dir / "bundle")
    print(f"done: iteration {run.iteration}, {run.total_steps} env steps in {run.wall_time:.0f} s; bundle {bundle}")
    if args.smoke:
        return _check_smoke(stats, bundle)
    return 0


def _check_smoke(stats: dict, bundle: Path) -> int:
    """Smoke mode's promise: finite losses, and an exported bundle that loads and acts finitely."""
    from impaired_loco import observation as obs_mod
    from impaired_loco.policy_bundle import PolicyBundle

    losses = {k: v for k, v in stats.items() if k.startswith(("loss/", "student/"))}
    if not all(np.isfinite(v) for v in losses.values()):
        print(f"smoke failed: non-finite losses {losses}", file=sys.stderr)
        return 1
    loaded = PolicyBundle.load(bundle)
    out = loaded.act(np.zeros(obs_mod.OBS_DIM), np.zeros((obs_mod.HISTORY_LENGTH, obs_mod.OBS_DIM)))
    if not np.all(np.isfinite(out.action)):
        print("smoke failed: bundle produced non-finite actions", file=sys.stderr)
        return 1
    print(f"smoke ok: losses {', '.join(f'{k}={v:.4g}' for k, v in losses.items())}; bundle loads and acts")
    return 0


def runner_from_checkpoint(path: Path, name: str | None = None) -> tuple[runner_mod.Runner, dict]:
    """A Runner holding a checkpoint's weights, counters and configuration (its own env is a single one), and
    the checkpoint itself. A missing file is a ValueError, which each command turns into one line."""
    if not Path(path).is_file():
        raise ValueError(f"no checkpoint at {path}")
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    cfg = runner_mod.config_from_dict(ckpt["config"])
    if name:
        cfg.name = name
    num_envs, cfg.env.num_envs = cfg.env.num_envs, 1
    run = runner_mod.Runner(cfg)
    cfg.env.num_envs = num_envs  # the metadata records the configuration the run trained with
    run.ac.load_state_dict(ckpt["model"])
    run.load_progress(ckpt)
    return run, ckpt


def cmd_export(args: argparse.Namespace) -> int:
    try:
        run, _ = runner_from_checkpoint(args.checkpoint, args.name)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    diagnosis = dict(zip(("tau_s", "hold_s", "confidence"), args.diagnosis_filter)) if args.diagnosis_filter else None
    print(run.export(args.out, description=args.description, diagnosis_filter=diagnosis))
    return 0


def calibrate_checkpoint(checkpoint: Path, out: Path, cfg: status_head.StatusHeadConfig,
                         progress: bool = True) -> dict:
    """calibrate-status: the checkpoint with its status head refitted, written to `out`; returns the report.
    A missing checkpoint or a policy without an estimator is a ValueError."""
    run, ckpt = runner_from_checkpoint(checkpoint)
    report = status_head.calibrate(run.ac.deployed(), run.cfg.env, cfg, progress=progress)
    report = {"commit": export.git_commit(), **report}  # the code that calibrated, beside the code that trained
    run.status_head_calibration = report
    # The original checkpoint with the refitted weights: its optimizer and RNG states stay, so a resume still works.
    ckpt["model"] = run.ac.state_dict()
    ckpt["status_head_calibration"] = report
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save(ckpt, out)
    return report


def cmd_calibrate_status(args: argparse.Namespace) -> int:
    torch.set_num_threads(2)
    cfg = status_head.StatusHeadConfig(num_envs=args.num_envs, steps=args.steps, seed=args.seed)
    try:
        report = calibrate_checkpoint(args.checkpoint, args.out, cfg, progress=not args.no_progress)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"held-out status accuracy {report['held_out_mean_accuracy_before']:.3f} -> "
          f"{report['held_out_mean_accuracy_after']:.3f} (mean over classes); wrote {args.out}")
    return 0


def cmd_distill_student(args: argparse.Namespace) -> int:
    torch.set_num_threads(2)
    try:
        cfg = distill.DistillConfig(iterations=args.iterations, num_envs=args.num_envs, seed=args.seed,
                                    warmup_iterations=args.warmup_iterations, learning_rate=args.learning_rate,
                                    final_lr_fraction=args.final_lr_fraction,
                                    elliptic_cone_share=args.elliptic_cone_share,
                                    adaptive_faults=args.adaptive_faults)
        report = distill_checkpoint(args.checkpoint, args.out, cfg, progress=not args.no_progress)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    first, last = report["first"], report["last"]
    print(f"action match {first['student/action_match']:.4f} -> {last['student/action_match']:.4f}, L_KD "
          f"{first['student/kd_loss']:.4f} -> {last['student/kd_loss']:.4f}, falls per 1000 env steps "
          f"{first['falls_per_1000_env_steps']:.2f} -> {last['falls_per_1000_env_steps']:.2f}; wrote {args.out}")
    return 0


def distill_checkpoint(checkpoint: Path, out: Path, cfg: distill.DistillConfig, progress: bool = True) -> dict:
    """distill-student: the checkpoint with its student distilled, written to `out`; returns the report.
    A missing checkpoint or a policy without an estimator is a ValueError."""
    run, ckpt = runner_from_checkpoint(checkpoint)
    report = distill.distill(run, cfg, progress=progress)
    report = {"commit": export.git_commit(), **report}
    # A distillation of a distilled checkpoint adds a segment. The student's new weights invalidate a status head
    # calibrated on the old features.
    run.student_distillation.append(report)
    run.status_head_calibration = None
    ckpt.update(model=run.ac.state_dict(), student_distillation=run.student_distillation, status_head_calibration=None)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save(ckpt, out)
    return report


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="impaired_loco.train.cli", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    train = sub.add_parser("train", help="train a policy (PPO + random joint masking + estimator + curriculum)")
    train.add_argument("--name", help=f"run name: runs/<name>/ holds logs and checkpoints (default {DEFAULT_NAME}; "
                       "with --smoke a fresh smoke_<UTC time>)")
    train.add_argument("--variant", default="fault_aware", choices=list(runner_mod.VARIANTS),
                       help="fault_aware = the paper's method; baseline = no masking, no estimator")
    train.add_argument("--iterations", type=int, default=3000, help="total PPO iterations (a resumed run continues to it)")
    train.add_argument("--num-envs", type=int, default=1024)
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--checkpoint-interval", type=int, default=50)
    train.add_argument("--log-dir", type=Path, default=Path("runs"), help="TensorBoard logs and checkpoints (outside git)")
    train.add_argument("--resume", action="store_true", help="continue from runs/<name>/latest.pt")
    train.add_argument("--init-from", metavar="BUNDLE",
                       help="fine-tune a policy bundle (name or path): its weights, a teacher fitted to its student "
                            "and a warmed-up critic (impaired_loco/train/warm_start.py); ignored with --resume")
    train.add_argument("--thresholds", type=float, nargs=3, metavar=("L1", "L2", "L3"),
                       help="curriculum reward thresholds per second (knee, hip pitch, hip roll)")
    train.add_argument("--smoke", action="store_true", help="a few tiny iterations: checks the pipeline in seconds "
                       "(the whole line: python -m impaired_loco.train.recipe run RECIPE --smoke)")
    train.add_argument("--no-progress", action="store_true", help="no progress bar (for log files)")
    train.set_defaults(func=cmd_train)
    exp = sub.add_parser("export", help="export a checkpoint as a policy bundle")
    exp.add_argument("checkpoint", type=Path)
    exp.add_argument("out", type=Path, help="bundle directory, e.g. policies/go1_fault_aware")
    exp.add_argument("--name", help="bundle name (default: the run name)")
    exp.add_argument("--description", help="what the bundle is, written into its metadata")
    exp.add_argument("--diagnosis-filter", type=float, nargs=3, metavar=("TAU_S", "HOLD_S", "CONFIDENCE"),
                     help="the bundle's own diagnosis filter (impaired_loco/diagnosis.py; default: its defaults)")
    exp.set_defaults(func=cmd_export)
    cal = sub.add_parser("calibrate-status", help="refit the estimator's joint-status head on rollouts of the "
                         "deployed actor (actions unchanged); see impaired_loco/train/status_head.py")
    cal.add_argument("checkpoint", type=Path)
    cal.add_argument("out", type=Path, help="calibrated checkpoint to write, e.g. runs/go1_fault_aware/calibrated.pt")
    cal.add_argument("--num-envs", type=int, default=status_head.StatusHeadConfig.num_envs)
    cal.add_argument("--steps", type=int, default=status_head.StatusHeadConfig.steps, help="control steps of rollouts")
    cal.add_argument("--seed", type=int, default=status_head.StatusHeadConfig.seed)
    cal.add_argument("--no-progress", action="store_true", help="no progress bar (for log files)")
    cal.set_defaults(func=cmd_calibrate_status)
    dis = sub.add_parser("distill-student", help="train the student alone on rollouts it drives (DAgger), before "
                         "calibrate-status; see impaired_loco/train/distill.py")
    dis.add_argument("checkpoint", type=Path)
    dis.add_argument("out", type=Path, help="checkpoint to write, e.g. runs/go1_fault_aware/distilled.pt")
    dis.add_argument("--iterations", type=int, default=distill.DistillConfig.iterations,
                     help="rollouts of 24 control steps per env, each followed by a student update")
    dis.add_argument("--num-envs", type=int, default=distill.DistillConfig.num_envs)
    dis.add_argument("--seed", type=int, default=distill.DistillConfig.seed)
    dis.add_argument("--warmup-iterations", type=int, default=distill.DistillConfig.warmup_iterations,
                     help="rollouts before the first update: every env of the fresh environment starts standing")
    dis.add_argument("--learning-rate", type=float, help="the student's (default: the run's PPO student rate)")
    dis.add_argument("--final-lr-fraction", type=float, default=distill.DistillConfig.final_lr_fraction,
                     help="the learning rate falls linearly to this fraction of its start by the last iteration")
    dis.add_argument("--elliptic-cone-share", type=float,
                     help="share of the rollout envs with the model's elliptic friction cones (at most the run's "
                          "condim-6 share; default: the run's)")
    dis.add_argument("--adaptive-faults", type=float,
                     help="share of the fault episodes drawn by the student's own difficulty, from where the run's "
                          "sampler ended (default: the run's share)")
    dis.add_argument("--no-progress", action="store_true", help="no progress bar (for log files)")
    dis.set_defaults(func=cmd_distill_student)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
