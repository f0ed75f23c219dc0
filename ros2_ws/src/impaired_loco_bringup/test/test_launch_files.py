"""The workspace's launch files (bring-up's, teleop's joy.launch.py): valid Python everywhere; built into launch
descriptions where `launch` is installed."""

from __future__ import annotations

import importlib.util
import py_compile
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2]
FILES = sorted(SRC.glob("*/launch/*.launch.py"))


def test_the_launch_files_exist():
    assert {f"{f.parent.parent.name}/{f.name}" for f in FILES} >= {
        "impaired_loco_bringup/bringup.launch.py", "impaired_loco_bringup/demo.launch.py",
        "impaired_loco_teleop/joy.launch.py"}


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
