"""The onboard path needs no torch: the nodes import none, and the policy node runs its bundle's actor.onnx.

Each check runs in a subprocess whose `import torch` fails (a meta-path blocker in a sitecustomize put first on
PYTHONPATH), as on the onboard image, which installs no torch (docker/Dockerfile.onboard).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from impaired_loco.policy_bundle import POLICIES_DIR, PolicyBundle
from impaired_loco_bringup.processes import executable_path, isolated_env

BLOCKER = '''\
import importlib.abc
import sys


class _NoTorch(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ModuleNotFoundError(f"No module named {name!r} (blocked: the onboard image has no torch)")
        return None


sys.meta_path.insert(0, _NoTorch())
'''

# The modules the onboard containers run (bridges, policy, fault manager, recorder, teleop, report).
ONBOARD_MODULES = (
    "impaired_loco.policy_bundle",
    "impaired_loco_controller.policy_node",
    "impaired_loco_controller.fault_manager_node",
    "impaired_loco_recording.trial_recorder_node",
    "impaired_loco_teleop.teleop_keyboard",
    "impaired_loco_recording.trial_report",
    "impaired_loco_bringup.cli",
    "go1_sim_bridge.sim_bridge_node",
    "go1_hw_bridge.hw_bridge_node",
    "go1_hw_bridge.go1_emulator",
    "go1_hw_bridge.can_motor_emulator",
)


@pytest.fixture(scope="module")
def no_torch_env(tmp_path_factory) -> dict[str, str]:
    site = tmp_path_factory.mktemp("no_torch")
    (site / "sitecustomize.py").write_text(BLOCKER)
    env = isolated_env()
    env["PYTHONPATH"] = os.pathsep.join([str(site), *filter(None, [env.get("PYTHONPATH")])])
    env["PYTHONUNBUFFERED"] = "1"
    return env


def run_python(code: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)


def test_the_blocker_blocks_torch(no_torch_env):
    result = run_python("import torch", no_torch_env)
    assert result.returncode != 0 and "blocked: the onboard image has no torch" in result.stderr


def test_onboard_modules_import_without_torch(no_torch_env):
    code = ("import importlib, sys\n"
            f"for name in {ONBOARD_MODULES!r}:\n"
            "    importlib.import_module(name)\n"
            "print(sorted(m for m in sys.modules if m == 'torch' or m.startswith('torch.')))\n")
    result = run_python(code, no_torch_env)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize("name", ["go1_fault_aware", "go1_baseline"])
def test_bundle_acts_without_torch_as_torchscript_does(name, no_torch_env):
    rng = np.random.default_rng(3)
    obs, history = rng.normal(size=(4, 65)), rng.normal(size=(4, 30, 65))
    code = ("import json, sys\nimport numpy as np\nfrom impaired_loco.policy_bundle import PolicyBundle\n"
            f"b = PolicyBundle.load({name!r}, backend='onnxruntime', threads=1)\n"
            "obs, history = (np.array(a) for a in json.loads(sys.stdin.readline()))\n"
            "out = b.act(obs, history)\n"
            "print(json.dumps([out.action.tolist(), out.latent.tolist(), out.status_prob.tolist()]))\n")
    result = subprocess.run([sys.executable, "-c", code], env=no_torch_env, capture_output=True, text=True,
                            timeout=300, input=json.dumps([obs.tolist(), history.tolist()]) + "\n")
    assert result.returncode == 0, result.stderr[-3000:]
    action, latent, prob = (np.array(a) for a in json.loads(result.stdout.strip().splitlines()[-1]))
    reference = PolicyBundle.load(name, backend="torchscript").act(obs, history)
    np.testing.assert_allclose(action, reference.action, atol=1e-4)
    np.testing.assert_allclose(prob, reference.status_prob, atol=1e-4)
    assert latent.shape == reference.latent.shape


def test_torchscript_backend_without_torch_is_a_clear_error(no_torch_env):
    code = ("from impaired_loco.policy_bundle import BundleError, PolicyBundle\n"
            "try:\n    PolicyBundle.load('go1_fault_aware', backend='torchscript')\n"
            "except BundleError as exc:\n    print(exc)\n")
    result = run_python(code, no_torch_env)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "needs torch" in result.stdout and "'onnxruntime'" in result.stdout


def wait_for_line(proc: subprocess.Popen, text: str, timeout: float) -> list[str]:
    """Lines the process wrote up to the first one containing `text` (fails at EOF or after `timeout`)."""
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    pytest.fail(f"no line with {text!r} from the process:\n{''.join(lines)[-3000:]}")


@pytest.mark.integration
def test_policy_node_runs_and_stops_without_torch(no_torch_env):
    """The installed policy_node, default backend (onnxruntime), starts, loads and warms up the bundle's
    actor.onnx, and stops cleanly on SIGTERM, all in a process where torch cannot be imported."""
    exe = executable_path("impaired_loco_controller", "policy_node")
    proc = subprocess.Popen([str(exe), "--ros-args", "-p", "policy:=go1_fault_aware"], env=no_torch_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for_line(proc, "loaded bundle 'go1_fault_aware'", timeout=120)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out[-3000:]
    assert "Traceback" not in out


def test_policy_node_refuses_the_torchscript_backend_without_torch(no_torch_env):
    exe = executable_path("impaired_loco_controller", "policy_node")
    result = subprocess.run([str(exe), "--ros-args", "-p", "inference_backend:=torchscript"], env=no_torch_env,
                            capture_output=True, text=True, timeout=120)
    out = result.stdout + result.stderr
    assert result.returncode == 1, out[-3000:]
    assert "cannot start" in out and "needs torch" in out and "Traceback" not in out


def test_shipped_bundles_carry_the_checked_onnx_file():
    for meta_path in sorted(POLICIES_DIR.glob("*/metadata.json")):
        record = json.loads(meta_path.read_text())["onnx"]
        assert (meta_path.parent / record["file"]).is_file()
        assert record["parity_max_abs_error"] <= record["parity_tolerance"] <= 1e-4
