"""What every ROS package's tests share: pytest loads this file for each test under ros2_ws/src.

- A test's own folder is importable, so its rig modules next to it import by name (`from hw_bridge_rig import
  ...`); pytest runs with --import-mode=importlib, which does not add it.
- test_support/ holds the helpers tests of several packages use (node_host: a node hosted in the test's process).
- The `graph` fixture: a graph client on a private domain.
- The `bundle` fixture: the shipped go1_fault_aware bundle on onnxruntime (the test skips without one).
- The `ros2_env` fixture: the environment of the real ROS 2 command line (../shared/ros2cli, installed on first use).
"""

from __future__ import annotations

import fcntl
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "test_support"))

REPO = Path(__file__).resolve().parents[2]
ROS2CLI = REPO.parent / "shared" / "ros2cli"  # the sources of launch, launch_ros and ros2cli
BUILD = REPO / "ros2_ws" / "build" / "ros2cli"


def pytest_collect_file(file_path: Path, parent) -> None:
    folder = str(file_path.parent)
    if file_path.name.startswith("test_") and file_path.suffix == ".py" and folder not in sys.path:
        sys.path.insert(0, folder)


@pytest.fixture
def graph(monkeypatch) -> Iterator:
    """A client on a free private domain, discovering on this host only (as the stack's processes do). The graph
    client is bring-up's: only tests that run nodes of several packages use it, and they live there."""
    from impaired_loco_bringup.graph_client import GraphClient

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    client = GraphClient.on_free_domain("test_client")
    yield client
    client.close()


@pytest.fixture(scope="module")
def ros2_env() -> dict[str, str]:
    """The environment of a shell that sourced scripts/env.sh and the ros2cli install (installed on first use)."""
    if not (ROS2CLI / "install.sh").is_file():
        pytest.skip(f"no ROS 2 command line sources at {ROS2CLI}")
    BUILD.parent.mkdir(parents=True, exist_ok=True)
    with open(BUILD.parent / ".ros2cli-install.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another test process may be installing it now
        done = subprocess.run(["bash", str(ROS2CLI / "install.sh"), str(REPO / ".venv"), str(BUILD)],
                              capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout + done.stderr
    shell = f"source {REPO / 'scripts' / 'env.sh'} >/dev/null && source {BUILD / 'env.sh'} && env -0"
    out = subprocess.run(["bash", "-c", shell], capture_output=True, cwd=REPO, check=True, timeout=120).stdout
    env = dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)
    from impaired_loco_bringup.processes import isolated_env

    return isolated_env(base=env)


@pytest.fixture(scope="module")
def bundle():
    """The shipped go1_fault_aware bundle, run by onnxruntime; a test that needs it skips where it is absent."""
    from impaired_loco import policy_bundle

    try:
        return policy_bundle.PolicyBundle.load("go1_fault_aware", backend="onnxruntime")
    except policy_bundle.BundleError as exc:
        pytest.skip(f"no trained bundle: {exc}")
