"""Export a trained actor as a self-describing policy bundle (see impaired_loco.policy_bundle)."""

from __future__ import annotations

import argparse
import copy
import json
import subprocess
from pathlib import Path

import torch

from impaired_loco import policy_bundle
from impaired_loco.train.networks import DeployedActor, default_deployed_actor

DEFAULT_COMMAND_RANGES: list[list[float]] = [[-1.0, 1.5], [-0.3, 0.3], [-0.5, 0.5]]  # vx, vy m/s; yaw rad/s


def git_commit() -> str:
    """The commit the code came from, with '+dirty' when tracked code had changes.

    Changes under policies/ (bundles being exported, their evaluation) are data, not code, and do not count.
    """
    root = policy_bundle.REPO_ROOT
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":!policies"],
                               cwd=root, capture_output=True, text=True).stdout.strip()
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def export_bundle(
    actor: DeployedActor,
    out_dir: Path,
    name: str,
    command_ranges: list[list[float]],
    training: dict,
    description: str,
    commit: str | None = None,
) -> Path:
    """Script `actor` and write `actor.pt` + `metadata.json` into `out_dir`; returns the directory.

    `commit` is the code the weights were trained with; None means the checkout doing the export.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scripted = torch.jit.script(copy.deepcopy(actor).eval())
    scripted.save(str(out_dir / policy_bundle.ACTOR_FILE))
    metadata = {
        "name": name,
        "description": description,
        "estimator": actor.has_student,
        "latent_dim": actor.latent_dim,
        "status_classes": ["normal"] + [f"{j}" for j in policy_bundle.spec.JOINT_SHORT_NAMES],
        "command_ranges": command_ranges,
        "commit": commit or git_commit(),
        "training": training,
        **policy_bundle.contract(),
    }
    (out_dir / policy_bundle.METADATA_FILE).write_text(json.dumps(metadata, indent=2) + "\n")
    return out_dir


def export_random_bundle(out_dir: Path, estimator: bool = True, seed: int = 0) -> Path:
    """A randomly initialised bundle of the shipped shape, to exercise the runtime before training."""
    torch.manual_seed(seed)
    actor = default_deployed_actor(estimator)
    return export_bundle(
        actor, out_dir, name=Path(out_dir).name, command_ranges=DEFAULT_COMMAND_RANGES,
        training={"kind": "random-init", "seed": seed}, description="untrained, for plumbing tests only",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description="Export a randomly initialised policy bundle (plumbing tests).")
    parser.add_argument("out_dir", type=Path, help="directory to write the bundle into")
    parser.add_argument("--no-estimator", action="store_true", help="baseline shape: policy without estimator")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(export_random_bundle(args.out_dir, estimator=not args.no_estimator, seed=args.seed))


if __name__ == "__main__":
    main()
