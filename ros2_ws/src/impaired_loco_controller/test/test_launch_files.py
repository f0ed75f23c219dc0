"""The launch files: valid Python everywhere; built into launch descriptions where `launch` is installed."""

from __future__ import annotations

import importlib.util
import py_compile
from pathlib import Path

import pytest

LAUNCH_DIR = Path(__file__).resolve().parent.parent / "launch"
FILES = sorted(LAUNCH_DIR.glob("*.launch.py"))


def test_both_launch_files_exist():
    assert {f.name for f in FILES} >= {"bringup.launch.py", "demo.launch.py"}


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_launch_file_compiles(path, tmp_path):
    py_compile.compile(str(path), cfile=str(tmp_path / "out.pyc"), doraise=True)


@pytest.mark.skipif(importlib.util.find_spec("launch_ros") is None,
                    reason="launch/launch_ros are not installable in the pip world (full ROS install only)")
@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_launch_file_builds_a_description(path):
    spec = importlib.util.spec_from_file_location(path.stem.replace(".", "_"), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    assert description.entities
