"""Loading and running a self-describing policy bundle (`policies/<name>/`).

A bundle is a directory with
  * `actor.pt`: TorchScript, forward(obs (B, OBS_DIM), history (B, H, OBS_DIM)) ->
    (action (B, 12), latent (B, k), status_logits (B, 13)); the student estimator and the policy in one
    module, so they cannot be paired wrongly;
  * `metadata.json`: observation layout, scales, clips, history length, default pose, action scale, PD gains,
    control rate, joint order, command ranges, training configuration and the commit it came from.

The TorchScript file is the one serialization of the weights. The `onnxruntime` backend converts it to
ONNX in memory at load time and checks that both agree, so a bundle never carries two models that could drift.

The loader refuses a bundle whose contract differs from this code's robot spec and observation builder,
so a joint-order or observation mismatch is an error at start-up, not a robot that kicks.
"""

from __future__ import annotations

import io
import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from impaired_loco import observation as obs_mod
from impaired_loco import robot_spec as spec

REPO_ROOT: Path = Path(__file__).resolve().parent.parent
POLICIES_DIR: Path = REPO_ROOT / "policies"
ACTOR_FILE: str = "actor.pt"
METADATA_FILE: str = "metadata.json"
FORMAT_VERSION: int = 1
BACKENDS: tuple[str, ...] = ("torchscript", "onnxruntime")
# Largest difference allowed between the ONNX Runtime and TorchScript outputs of the same actor (float32).
BACKEND_PARITY_TOL: float = 1e-4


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
    if not (path / METADATA_FILE).is_file() or not (path / ACTOR_FILE).is_file():
        available = sorted(p.name for p in POLICIES_DIR.glob("*") if (p / METADATA_FILE).is_file())
        raise BundleError(
            f"no policy bundle at '{name_or_path}' (need {METADATA_FILE} and {ACTOR_FILE}); "
            f"bundles in {POLICIES_DIR}: {', '.join(available) or 'none'}"
        )
    return path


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


class PolicyBundle:
    """A loaded bundle, ready to act at batch size 1 (the robot) or B (evaluation)."""

    def __init__(self, path: Path, metadata: dict, actor: torch.jit.ScriptModule, backend: str = "torchscript") -> None:
        self.path = path
        self.metadata = metadata
        self.actor = actor
        self.backend = backend
        self._onnx = _OnnxActor(actor, int(metadata["history_length"])) if backend == "onnxruntime" else None
        self.name = metadata.get("name", path.name)
        self.has_estimator: bool = bool(metadata.get("estimator", False))
        self.command_ranges = np.array(metadata["command_ranges"], dtype=np.float64)  # (3, 2): vx, vy, yaw
        self.kp = np.array(metadata["kp"], dtype=np.float64)
        self.kd = np.array(metadata["kd"], dtype=np.float64)
        self.history_length = int(metadata["history_length"])

    @classmethod
    def load(cls, name_or_path: str | Path, backend: str = "torchscript") -> "PolicyBundle":
        """Load and check a bundle; `backend` runs it with TorchScript or ONNX Runtime (see BACKENDS).

        Raises:
            BundleError: when files are missing, the contract differs from this code, or the backend
                is unknown, not installed, or disagrees with TorchScript.
        """
        if backend not in BACKENDS:
            raise BundleError(f"unknown inference backend '{backend}'; valid: {', '.join(BACKENDS)}")
        path = resolve_bundle_path(name_or_path)
        try:
            metadata = json.loads((path / METADATA_FILE).read_text())
            actor = torch.jit.load(str(path / ACTOR_FILE), map_location="cpu")
        except (OSError, ValueError, RuntimeError) as exc:
            raise BundleError(f"cannot read bundle {path}: {exc}") from exc
        expected = contract()
        mismatched = [k for k, v in expected.items() if metadata.get(k) != v]
        if mismatched:
            raise BundleError(
                f"bundle {path} was exported for a different robot spec or observation "
                f"(mismatched: {', '.join(mismatched)}); re-export it with this code"
            )
        actor.eval()
        return cls(path, metadata, actor, backend)

    @torch.no_grad()
    def act(self, obs: np.ndarray, history: np.ndarray) -> PolicyOutput:
        """Run estimator + policy. obs (OBS_DIM,) or (B, OBS_DIM); history (H, OBS_DIM) or (B, H, OBS_DIM)."""
        single = obs.ndim == 1
        o = np.atleast_2d(obs).astype(np.float32)
        h = (history[None] if single else history).astype(np.float32)
        if self._onnx is not None:
            action, latent, logits = self._onnx(o, h)
        else:
            action, latent, logits = (t.numpy() for t in self.actor(torch.from_numpy(o), torch.from_numpy(h)))
        exp = np.exp(logits - logits.max(axis=-1, keepdims=True))
        prob = exp / exp.sum(axis=-1, keepdims=True)
        out = [t.astype(np.float64) for t in (action, latent, prob)]
        if single:
            out = [t[0] for t in out]
        return PolicyOutput(*out)


class _OnnxActor:
    """`actor` converted to an ONNX Runtime session (one thread, as batch-1 inference wants), parity-checked."""

    def __init__(self, actor: torch.jit.ScriptModule, history_length: int) -> None:
        try:
            import onnxruntime as ort  # noqa: PLC0415 - optional backend
        except ImportError:
            raise BundleError("inference backend 'onnxruntime' needs: pip install onnx onnxruntime") from None
        obs = torch.randn(2, obs_mod.OBS_DIM)
        history = torch.randn(2, history_length, obs_mod.OBS_DIM)
        buffer = io.BytesIO()
        try:
            with warnings.catch_warnings():
                # The TorchScript-based exporter is the one that takes a ScriptModule; its deprecation notices
                # are known (torch is pinned, and a test checks the conversion) and would only clutter the log.
                warnings.simplefilter("ignore")
                torch.onnx.export(actor, (obs, history), buffer, dynamo=False, input_names=["obs", "history"],
                                  output_names=["action", "latent", "logits"],
                                  dynamic_axes={"obs": {0: "batch"}, "history": {0: "batch"}})
        except Exception as exc:  # noqa: BLE001 - any exporter failure means this backend cannot run the bundle
            raise BundleError(f"cannot convert the bundle to ONNX: {exc}") from exc
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        self._session = ort.InferenceSession(buffer.getvalue(), options, providers=["CPUExecutionProvider"])
        # A bundle without estimator ignores the history, and the ONNX graph then has no such input.
        self._takes_history = any(i.name == "history" for i in self._session.get_inputs())
        with torch.no_grad():
            reference = [t.numpy() for t in actor(obs, history)]
        outputs = self(obs.numpy(), history.numpy())
        if [a.shape for a in outputs] != [b.shape for b in reference]:
            raise BundleError("ONNX Runtime and TorchScript outputs differ in shape")
        worst = max(float(np.abs(a - b).max(initial=0.0)) for a, b in zip(outputs, reference))
        if worst > BACKEND_PARITY_TOL:
            raise BundleError(f"ONNX Runtime disagrees with TorchScript by {worst:.2e} (> {BACKEND_PARITY_TOL:g})")

    def __call__(self, obs: np.ndarray, history: np.ndarray) -> list[np.ndarray]:
        """(action, latent, logits) for float32 obs (B, OBS_DIM) and history (B, H, OBS_DIM)."""
        feeds = {"obs": obs, "history": history} if self._takes_history else {"obs": obs}
        return self._session.run(None, feeds)
