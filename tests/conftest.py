"""Fixtures shared by the tests of tests/ (the ROS packages' tests have ros2_ws/src/conftest.py)."""

from pathlib import Path

import pytest

from impaired_loco.train.export import export_random_bundle


@pytest.fixture
def random_bundle(tmp_path: Path) -> Path:
    """A randomly initialised bundle of the shipped shape (an untrained policy: it does not walk), in tmp_path/rand."""
    return export_random_bundle(tmp_path / "rand")
