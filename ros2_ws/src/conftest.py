"""What every ROS package's tests share: pytest loads this file for each test under ros2_ws/src.

- A test's own folder is importable, so its rig modules next to it import by name (`from hw_bridge_rig import
  ...`); pytest runs with --import-mode=importlib, which does not add it.
- test_support/ holds the helpers tests of several packages use (node_host: a node hosted in the test's process).
- The `graph` fixture: a graph client on a private domain.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "test_support"))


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
