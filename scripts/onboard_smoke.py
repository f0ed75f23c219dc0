#!/usr/bin/env python3
"""Install the onboard set as the image does, on this machine, and run what the robot runs with it.

    python scripts/onboard_smoke.py /tmp/onboard-venv       (needs the package index; a minute or two)

A fresh venv gets the lock's [apt] pins first (standing in for apt's copies: numpy 1.26.4 and the rest), then
requirements-onboard.txt with the lock as constraints and unitree-legged-sdk with --no-deps, exactly the pip
commands of docker/Dockerfile.onboard. Then, in that venv and without torch (there is none), it loads every
shipped bundle with onnxruntime and acts, steps the MuJoCo model, opens the SDK's UDP endpoint, writes a plot and
imports the recording and CAN libraries. It shows that the lock's versions work together at run time with
noble's numpy; this machine's interpreter and CPU stand in for the image's (CPython 3.12 on arm64 is not here).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import onboard_lock  # noqa: E402 - the lock's parser, next to this script

SMOKE = '''
import sys
import numpy as np
from impaired_loco.policy_bundle import POLICIES_DIR, PolicyBundle
for meta in sorted(POLICIES_DIR.glob("*/metadata.json")):
    out = PolicyBundle.load(meta.parent.name, backend="onnxruntime", threads=1).act(np.zeros(65), np.zeros((30, 65)))
    assert np.all(np.isfinite(out.action)), meta.parent.name
    print(f"{meta.parent.name}: onnxruntime acts")
import mujoco
from impaired_loco import model
m = model.load_model()
d = mujoco.MjData(m)
for _ in range(250):
    mujoco.mj_step(m, d)
print("mujoco: 250 steps of the Go1 model")
from unitree_legged_sdk import robot_interface as sdk
sdk.UDP(0xFF, 0, "127.0.0.1", 9)
print("unitree_legged_sdk: UDP endpoint")
import can, mcap, mcap_ros2.decoder, rosbags.rosbag2
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
plt.plot([0, 1])
plt.savefig(sys.argv[1])
print("python-can, mcap, rosbags, matplotlib: ok")
assert "torch" not in sys.modules
print(f"numpy {np.__version__}; no torch")
'''


def pip(python: Path, *args: str) -> None:
    subprocess.run([str(python), "-m", "pip", "install", "--quiet", *args], env=onboard_lock.pip_env(), check=True)


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    target = Path(argv[0])
    if reason := onboard_lock.registry_problem():
        print(f"onboard_smoke: not run: {reason}", file=sys.stderr)
        return 2
    lock = onboard_lock.parse_lock()
    venv.create(target, with_pip=True, clear=True)
    python = target / "bin" / "python"
    with tempfile.TemporaryDirectory() as tmp:
        apt = onboard_lock.constraints_file(lock["apt"], Path(tmp))
        pip(python, "-r", str(apt))
        pip(python, "-r", str(onboard_lock.REQUIREMENTS), "-c", str(onboard_lock.LOCK))
        pip(python, "--no-deps", "-c", str(onboard_lock.LOCK), *[p.name for p in lock["no-deps"].values()])
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        result = subprocess.run([str(python), "-c", SMOKE, str(Path(tmp) / "plot.png")], env=env)
    print("onboard_smoke: " + ("ok" if result.returncode == 0 else f"failed ({result.returncode})"))
    return result.returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
