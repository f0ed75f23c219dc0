"""Loading and running a self-describing policy bundle (`policies/<name>/`).

A bundle is a directory with
  * `actor.pt`: TorchScript, forward(obs (B, OBS_DIM), history (B, H, OBS_DIM)) ->
    (action (B, 12), latent (B, k), status_logits (B, 13)); the student estimator and the policy in one
    module, so they cannot be paired wrongly;
  * `actor.onnx`: the same module exported to ONNX when the bundle is written (impaired_loco.train.export),
    its outputs checked against TorchScript to BACKEND_PARITY_TOL there; what the robot runs, with
    ONNX Runtime and without torch;
  * `metadata.json`: observation layout, scales, clips, history length, default pose, action scale, PD gains,
    control rate, joint order, command ranges, training configuration, the commit it came from, and under
    "onnx" the SHA-256 of both model files as they were when the ONNX file was checked.

TorchScript is the serialization training writes; the ONNX file is derived from it. The loader refuses a
bundle whose model files do not have the recorded hashes (one replaced without re-exporting the other) or an
actor.onnx with no recorded hash, a bundle whose command ranges are not finite, ordered ranges around zero, and a
bundle whose contract differs from this code's robot spec and observation builder, so a joint-order or
observation mismatch is an error at start-up, not a robot that kicks.

This module never imports torch unless the torchscript backend is asked for: the onboard image has none.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from impaired_loco import observation as obs_mod
from impaired_loco import robot_spec as spec

REPO_ROOT: Path = Path(__file__).resolve().parent.parent
POLICIES_DIR: Path = REPO_ROOT / "policies"
ACTOR_FILE: str = "actor.pt"
ONNX_FILE: str = "actor.onnx"
METADATA_FILE: str = "metadata.json"
FORMAT_VERSION: int = 1
BACKENDS: tuple[str, ...] = ("torchscript", "onnxruntime")
# Largest difference allowed between the ONNX Runtime and TorchScript outputs of the same actor (float32).
BACKEND_PARITY_TOL: float = 1e-4
ONNX_INPUTS: tuple[str, ...] = ("obs", "history")
ONNX_OUTPUTS: tuple[str, ...] = ("action", "latent", "logits")


class BundleError(RuntimeError):
    """A bundle is missing, unreadable, or does not match this code's robot spec or observation."""


@dataclass(frozen=True)
class PolicyOutput:
    action: np.ndarray  # (12,) or (B, 12), as sent (before masking by any fault)
    latent: np.ndarray  # (k,) or (B, k): the estimator's z_hat
    status_prob: np.ndarray  # (13,) or (B, 13): class 0 normal, class j+1 joint j impaired


def resolve_bundle_path(name_or_path: str | Path) -> Path:
    """A bundle name under `policies/` or a directory path."""
    path = Path(name_or_path).expanduser()
    if not path.is_dir():
        path = POLICIES_DIR / str(name_or_path)
    if not (path / METADATA_FILE).is_file() or not ((path / ACTOR_FILE).is_file() or (path / ONNX_FILE).is_file()):
        available = sorted(p.name for p in POLICIES_DIR.glob("*") if (p / METADATA_FILE).is_file())
        raise BundleError(
            f"no policy bundle at '{name_or_path}' (need {METADATA_FILE} and {ACTOR_FILE} or {ONNX_FILE}); "
            f"bundles in {POLICIES_DIR}: {', '.join(available) or 'none'}"
        )
    return path


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def contract() -> dict:
    """What a bundle must agree with: written at export, checked at load."""
    return {
        "format_version": FORMAT_VERSION,
        "joint_names": list(spec.JOINT_NAMES),
        "default_joint_pos": spec.DEFAULT_JOINT_POS.tolist(),
        "action_scale": spec.ACTION_SCALE,
        "action_clip": obs_mod.ACTION_CLIP,
        "kp": [spec.POLICY_KP] * spec.NUM_JOINTS,
        "kd": [spec.POLICY_KD] * spec.NUM_JOINTS,
        "control_dt": spec.CONTROL_DT,
        "physics_dt": spec.PHYSICS_DT,
        "obs_dim": obs_mod.OBS_DIM,
        "obs_layout": obs_mod.layout(),
        "obs_clip": obs_mod.OBS_CLIP,
        "history_length": obs_mod.HISTORY_LENGTH,
    }


class TorchScriptActor:
    """`actor.pt` run with TorchScript: (action, latent, logits) as numpy arrays. Imports torch."""

    def __init__(self, file: Path, threads: int | None = None) -> None:
        try:
            import torch  # noqa: PLC0415 - only this backend needs torch; the onboard image has none
        except ImportError:
            raise BundleError("inference backend 'torchscript' needs torch, which is not installed "
                              "(the onboard image has none): use inference backend 'onnxruntime'") from None
        if not file.is_file():
            raise BundleError(f"bundle {file.parent} has no {ACTOR_FILE}: run it with inference backend 'onnxruntime'")
        if threads is not None:
            torch.set_num_threads(threads)
        try:
            self.module = torch.jit.load(str(file), map_location="cpu").eval()
        except (OSError, ValueError, RuntimeError) as exc:
            raise BundleError(f"cannot read {file}: {exc}") from exc
        self._torch = torch

    def __call__(self, obs: np.ndarray, history: np.ndarray) -> list[np.ndarray]:
        """(action, latent, logits) for float32 obs (B, OBS_DIM) and history (B, H, OBS_DIM)."""
        torch = self._torch
        with torch.no_grad():
            return [t.numpy() for t in self.module(torch.from_numpy(obs), torch.from_numpy(history))]


class OnnxRuntimeActor:
    """`actor.onnx` run with ONNX Runtime on the CPU: same call as TorchScriptActor, no torch."""

    def __init__(self, file: Path, threads: int | None = None) -> None:
        try:
            import onnxruntime as ort  # noqa: PLC0415 - a training machine may run torchscript only
        except ImportError:
            raise BundleError("inference backend 'onnxruntime' needs: pip install onnxruntime") from None
        if not file.is_file():
            raise BundleError(f"bundle {file.parent} has no {ONNX_FILE}; write it from {ACTOR_FILE} with "
                              f"`python -m impaired_loco.train.export --add-onnx {file.parent}` (needs torch and onnx)")
        options = ort.SessionOptions()
        # One thread by default: batch-1 inference is fastest there and leaves the other cores alone.
        options.intra_op_num_threads = 1 if threads is None else threads
        options.inter_op_num_threads = 1
        try:
            self._session = ort.InferenceSession(str(file), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # noqa: BLE001 - ONNX Runtime raises its own untyped errors for bad files
            raise BundleError(f"cannot load {file} with ONNX Runtime: {exc}") from exc
        # A bundle without estimator ignores the history, and the ONNX graph then has no such input.
        self._takes_history = any(i.name == "history" for i in self._session.get_inputs())

    def __call__(self, obs: np.ndarray, history: np.ndarray) -> list[np.ndarray]:
        """(action, latent, logits) for float32 obs (B, OBS_DIM) and history (B, H, OBS_DIM)."""
        feeds = {"obs": obs, "history": history} if self._takes_history else {"obs": obs}
        return self._session.run(list(ONNX_OUTPUTS), feeds)


def check_model_files(path: Path, metadata: dict) -> None:
    """Refuse model files other than those the bundle's ONNX export was checked against (metadata "onnx"), and
    an actor.onnx with no recorded hash: any file of that name, another bundle's included, would otherwise run."""
    record = metadata.get("onnx")
    if record is None:
        if (path / ONNX_FILE).is_file():
            raise BundleError(
                f"{path / ONNX_FILE} has no recorded SHA-256 (metadata.json has no 'onnx' entry), so nothing shows "
                f"it is this bundle's actor; re-export: python -m impaired_loco.train.export --add-onnx {path}"
            )
        return  # a bundle written before ONNX exports: actor.pt only (the onnxruntime backend refuses it)
    for key, name in (("sha256", ONNX_FILE), ("actor_pt_sha256", ACTOR_FILE)):
        file = path / name
        recorded = record.get(key) if isinstance(record, dict) else None
        if file.is_file() and not isinstance(recorded, str):
            raise BundleError(
                f"{file} has no recorded SHA-256 (metadata.json's 'onnx' entry has no '{key}'); "
                f"re-export: python -m impaired_loco.train.export --add-onnx {path}"
            )
        if file.is_file() and file_sha256(file) != recorded:
            raise BundleError(
                f"{file} is not the file the bundle's ONNX export was checked against (its SHA-256 differs from "
                f"metadata.json's 'onnx' entry); re-export: python -m impaired_loco.train.export --add-onnx {path}"
            )


def command_ranges_problem(ranges: object) -> str | None:
    """Why `ranges` is not a usable (3, 2) table of [min, max] for vx, vy, yaw rate, or None when it is.

    Each range must be finite, ordered and contain zero: zero is the stop command every timeout falls back to,
    and a NaN or inverted bound would turn a clamped command into NaN or into a push.
    """
    try:
        table = np.array(ranges, dtype=np.float64)
    except (TypeError, ValueError):
        return f"command_ranges {ranges!r} is not a table of numbers"
    if table.shape != (3, 2):
        return f"command_ranges has shape {table.shape}, expected (3, 2): [min, max] of vx, vy, yaw rate"
    for name, (low, high) in zip(("vx", "vy", "yaw rate"), table):
        if not (np.isfinite(low) and np.isfinite(high)):
            return f"command_ranges {name} [{low}, {high}] is not finite"
        if not low <= 0.0 <= high:
            return f"command_ranges {name} [{low}, {high}] is not an ordered [min, max] containing zero"
    return None


def checked_metadata(name_or_path: str | Path) -> tuple[Path, dict]:
    """(folder, metadata) of a bundle that passes every check PolicyBundle.load makes before it loads a model:
    the contract of this code, usable command ranges, the recorded model files.

    Raises:
        BundleError: when one of them fails.
    """
    path = resolve_bundle_path(name_or_path)
    try:
        metadata = json.loads((path / METADATA_FILE).read_text())
    except (OSError, ValueError) as exc:
        raise BundleError(f"cannot read bundle {path}: {exc}") from exc
    if not isinstance(metadata, dict):
        raise BundleError(f"bundle {path}: {METADATA_FILE} is not a JSON object")
    expected = contract()
    mismatched = [k for k, v in expected.items() if metadata.get(k) != v]
    if mismatched:
        raise BundleError(
            f"bundle {path} was exported for a different robot spec or observation "
            f"(mismatched: {', '.join(mismatched)}); re-export it with this code"
        )
    problem = command_ranges_problem(metadata.get("command_ranges"))
    if problem is not None:
        raise BundleError(f"bundle {path}: {problem}")
    check_model_files(path, metadata)
    return path, metadata


def read_command_ranges(name_or_path: str | Path) -> tuple[np.ndarray, str]:
    """((3, 2) [min, max] of vx, vy, yaw rate, bundle name) of a bundle the policy node would load, no model
    loaded: the teleop scales to them, the CLI and trial_report tell what the node clamps to.

    Raises:
        BundleError: when the bundle fails PolicyBundle.load's checks.
    """
    path, metadata = checked_metadata(name_or_path)
    return np.array(metadata["command_ranges"], dtype=np.float64), metadata.get("name", path.name)


class PolicyBundle:
    """A loaded bundle, ready to act at batch size 1 (the robot) or B (evaluation)."""

    def __init__(self, path: Path, metadata: dict, actor: TorchScriptActor | OnnxRuntimeActor,
                 backend: str = "torchscript") -> None:
        self.path = path
        self.metadata = metadata
        self.actor = actor
        self.backend = backend
        self.name = metadata.get("name", path.name)
        self.has_estimator: bool = bool(metadata.get("estimator", False))
        self.command_ranges = np.array(metadata["command_ranges"], dtype=np.float64)  # (3, 2): vx, vy, yaw
        self.kp = np.array(metadata["kp"], dtype=np.float64)
        self.kd = np.array(metadata["kd"], dtype=np.float64)
        self.history_length = int(metadata["history_length"])

    @classmethod
    def load(cls, name_or_path: str | Path, backend: str = "torchscript", threads: int | None = None) -> "PolicyBundle":
        """Load and check a bundle; `backend` runs it with TorchScript (actor.pt) or ONNX Runtime (actor.onnx).

        `threads`: inference threads (torch's are process-wide); None leaves the library's default.

        Raises:
            BundleError: when files are missing or not the checked ones, the contract differs from this code,
                or the backend is unknown or not installed.
        """
        if backend not in BACKENDS:
            raise BundleError(f"unknown inference backend '{backend}'; valid: {', '.join(BACKENDS)}")
        path, metadata = checked_metadata(name_or_path)
        if backend == "onnxruntime":
            actor: TorchScriptActor | OnnxRuntimeActor = OnnxRuntimeActor(path / ONNX_FILE, threads)
        else:
            actor = TorchScriptActor(path / ACTOR_FILE, threads)
        return cls(path, metadata, actor, backend)

    def act(self, obs: np.ndarray, history: np.ndarray) -> PolicyOutput:
        """Run estimator + policy. obs (OBS_DIM,) or (B, OBS_DIM); history (H, OBS_DIM) or (B, H, OBS_DIM)."""
        single = obs.ndim == 1
        o = np.atleast_2d(obs).astype(np.float32)
        h = (history[None] if single else history).astype(np.float32)
        action, latent, logits = self.actor(o, h)
        exp = np.exp(logits - logits.max(axis=-1, keepdims=True))
        prob = exp / exp.sum(axis=-1, keepdims=True)
        out = [t.astype(np.float64) for t in (action, latent, prob)]
        if single:
            out = [t[0] for t in out]
        return PolicyOutput(*out)
