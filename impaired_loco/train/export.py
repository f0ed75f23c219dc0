"""Export a trained actor as a self-describing policy bundle (see impaired_loco.policy_bundle)."""

from __future__ import annotations

import argparse
import copy
import importlib.metadata
import json
import subprocess
import warnings
from pathlib import Path

import numpy as np
import torch

from impaired_loco import observation as obs_mod
from impaired_loco import policy_bundle
from impaired_loco.train.networks import DeployedActor, default_deployed_actor

DEFAULT_COMMAND_RANGES: list[list[float]] = [[-1.0, 1.5], [-0.3, 0.3], [-0.5, 0.5]]  # vx, vy m/s; yaw rad/s
ONNX_OPSET = 17  # supported by every ONNX Runtime from 1.14 on
PARITY_BATCHES = (1, 7)  # batch sizes of the random inputs the ONNX file is checked on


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
    diagnosis_filter: dict[str, float] | None = None,
) -> Path:
    """Script `actor` and write `actor.pt`, `actor.onnx` and `metadata.json` into `out_dir`; returns the directory.

    `commit` is the code the weights were trained with; None means the checkout doing the export.
    `diagnosis_filter`: this bundle's `impaired_loco.diagnosis.DiagnosisConfig` fields; None keeps the defaults.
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
        **({"diagnosis_filter": diagnosis_filter} if diagnosis_filter else {}),
        **policy_bundle.contract(),
    }
    (out_dir / policy_bundle.METADATA_FILE).write_text(json.dumps(metadata, indent=2) + "\n")
    write_onnx(out_dir)
    return out_dir


def write_onnx(bundle_dir: Path) -> dict:
    """Export the bundle's `actor.pt` to `actor.onnx`, check it, and record it in `metadata.json`.

    The check runs ONNX Runtime (the robot's backend) and TorchScript on the same random inputs; a largest
    difference above policy_bundle.BACKEND_PARITY_TOL removes the file and raises BundleError. The metadata's
    "onnx" entry gets the hashes of both files, so a loader can tell that they are still the pair checked here;
    the rest of the metadata is left as it is. Returns that entry.
    """
    bundle_dir = Path(bundle_dir)
    meta_path, onnx_path = bundle_dir / policy_bundle.METADATA_FILE, bundle_dir / policy_bundle.ONNX_FILE
    metadata = json.loads(meta_path.read_text())
    actor = torch.jit.load(str(bundle_dir / policy_bundle.ACTOR_FILE), map_location="cpu").eval()
    gen = torch.Generator().manual_seed(0)
    history_length = int(metadata["history_length"])
    example = (torch.randn(2, obs_mod.OBS_DIM, generator=gen),
               torch.randn(2, history_length, obs_mod.OBS_DIM, generator=gen))
    with warnings.catch_warnings():
        # The TorchScript-based exporter is the one that takes a ScriptModule; its deprecation notices are known
        # (torch is pinned, and this check runs on every export) and would only clutter the log.
        warnings.simplefilter("ignore")
        torch.onnx.export(actor, example, str(onnx_path), dynamo=False, opset_version=ONNX_OPSET,
                          input_names=list(policy_bundle.ONNX_INPUTS), output_names=list(policy_bundle.ONNX_OUTPUTS),
                          dynamic_axes={"obs": {0: "batch"}, "history": {0: "batch"}})
    runtime = policy_bundle.OnnxRuntimeActor(onnx_path)
    worst = 0.0
    for batch in PARITY_BATCHES:
        obs = torch.randn(batch, obs_mod.OBS_DIM, generator=gen)
        history = torch.randn(batch, history_length, obs_mod.OBS_DIM, generator=gen)
        with torch.no_grad():
            reference = [t.numpy() for t in actor(obs, history)]
        outputs = runtime(obs.numpy(), history.numpy())
        if [a.shape for a in outputs] != [b.shape for b in reference]:
            onnx_path.unlink()
            raise policy_bundle.BundleError(f"{onnx_path}: ONNX Runtime and TorchScript outputs differ in shape")
        worst = max([worst] + [float(np.abs(a - b).max(initial=0.0)) for a, b in zip(outputs, reference)])
    if worst > policy_bundle.BACKEND_PARITY_TOL:
        onnx_path.unlink()
        raise policy_bundle.BundleError(f"{onnx_path}: ONNX Runtime disagrees with TorchScript by {worst:.2e} "
                                        f"(> {policy_bundle.BACKEND_PARITY_TOL:g})")
    record = {
        "file": policy_bundle.ONNX_FILE,
        "sha256": policy_bundle.file_sha256(onnx_path),
        "actor_pt_sha256": policy_bundle.file_sha256(bundle_dir / policy_bundle.ACTOR_FILE),
        "opset": ONNX_OPSET,
        "parity_max_abs_error": float(f"{worst:.3g}"),
        "parity_tolerance": policy_bundle.BACKEND_PARITY_TOL,
        "exported_with": {"torch": torch.__version__, "onnxruntime": importlib.metadata.version("onnxruntime")},
    }
    metadata["onnx"] = record
    meta_path.write_text(json.dumps(metadata, indent=2) + "\n")
    return record


def export_random_bundle(out_dir: Path, estimator: bool = True, seed: int = 0) -> Path:
    """A randomly initialised bundle of the shipped shape, to exercise the runtime before training."""
    torch.manual_seed(seed)
    actor = default_deployed_actor(estimator)
    return export_bundle(
        actor, out_dir, name=Path(out_dir).name, command_ranges=DEFAULT_COMMAND_RANGES,
        training={"kind": "random-init", "seed": seed}, description="untrained, for plumbing tests only",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description="Export a randomly initialised policy bundle (plumbing tests), "
                                     "or with --add-onnx (re)write an existing bundle's actor.onnx from its actor.pt.")
    parser.add_argument("out_dir", type=Path, help="directory to write the bundle into (the bundle, with --add-onnx)")
    parser.add_argument("--no-estimator", action="store_true", help="baseline shape: policy without estimator")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--add-onnx", action="store_true",
                        help="export the bundle's actor.pt to actor.onnx, check it, record it in metadata.json")
    args = parser.parse_args()
    if args.add_onnx:
        record = write_onnx(args.out_dir)
        print(f"{args.out_dir / record['file']}: ONNX Runtime within {record['parity_max_abs_error']:g} "
              f"of TorchScript")
        return
    print(export_random_bundle(args.out_dir, estimator=not args.no_estimator, seed=args.seed))


if __name__ == "__main__":
    main()
