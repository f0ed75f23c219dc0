"""Fixtures shared by the impaired_loco_controller tests."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from impaired_loco_controller.graph_client import GraphClient

# Tests share a rig module kept next to them (pytest runs with --import-mode=importlib).
sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture
def graph(monkeypatch) -> Iterator[GraphClient]:
    """A client on a free private domain, discovering on this host only (as the stack's processes do)."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    client = GraphClient.on_free_domain("test_client")
    yield client
    client.close()
