"""Every ament_python package.xml declares what its code imports, with the right kind of key.

ROS packages and the apt Python packages the onboard image has (numpy, PyYAML, pytest) are rosdep keys; what
comes from pip (requirements-onboard.txt) is named in a `pip-only:` comment and has no key, because a key such
as python3-can would make rosdep apt-install a copy that pip cannot replace. A package whose code starts another's
nodes (by name: `NodeSpec("go1_sim_bridge", ...)`) depends on it too. Nothing is declared that the code does not
use, except the launch tooling the launch files need.
"""

from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "ros2_ws" / "src"
PACKAGES = sorted(p.parent.name for p in SRC.glob("*/setup.py"))
# Python module -> rosdep key, for the apt Python packages the nodes and tests use.
APT_KEYS = {"numpy": "python3-numpy", "yaml": "python3-yaml", "pytest": "python3-pytest", "evdev": "python3-evdev",
            "hypothesis": "python3-hypothesis"}
# Python module -> PyPI name, for what only pip provides (requirements-onboard.txt / requirements.txt).
PIP_ONLY = {"impaired_loco": "impaired-loco", "mujoco": "mujoco", "onnxruntime": "onnxruntime", "PIL": "pillow",
            "can": "python-can", "unitree_legged_sdk": "unitree-legged-sdk", "rosbags": "rosbags",
            "matplotlib": "matplotlib", "mcap": "mcap", "mcap_ros2": "mcap-ros2-support", "torch": "torch"}
# Declared though no module imports them: `ros2 launch` and the launch files' imports are launch tooling.
LAUNCH_TOOLING = {"launch", "launch_ros", "ros2launch"}
WORKSPACE = set(PACKAGES) | {"impaired_loco_interfaces"}


def imports(paths: list[Path]) -> set[str]:
    """The top-level modules these files import, and the workspace packages they name in a string (whose
    executables, parameter files or share directories they use)."""
    found = set()
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
            elif isinstance(node, ast.Constant) and node.value in WORKSPACE:
                found.add(node.value)
    return found - set(sys.stdlib_module_names) - {"__future__"}


def manifest(package: str) -> tuple[dict[str, set[str]], set[str]]:
    """tag -> declared keys, and the PyPI names of its pip-only comments."""
    text = (SRC / package / "package.xml").read_text()
    root = ET.fromstring(text)
    declared = {tag: {e.text for e in root.iter(tag)} for tag in ("depend", "exec_depend", "test_depend")}
    pip_only = {name for m in re.finditer(r"<!--\s*pip-only[^:]*:([^\n]*)", text) for name in m[1].split()}
    return declared, pip_only


def needed(modules: set[str], package: str) -> tuple[set[str], set[str]]:
    """(rosdep keys, pip-only PyPI names) for these imported modules."""
    # The tests' own helper modules, those all packages' tests share (src/test_support) and the repository's
    # benchmarks some tests run (test_command_slew.py).
    local = {package} | {p.stem for d in (SRC / package / "test", SRC / "test_support", ROOT / "benchmarks")
                         for p in d.glob("*.py")}
    unknown = modules - local - WORKSPACE - set(APT_KEYS) - set(PIP_ONLY)
    ros = {m for m in unknown if re.fullmatch(r"[a-z][a-z0-9_]*", m)}  # ROS packages are importable by their name
    keys = {APT_KEYS[m] for m in modules if m in APT_KEYS} | ros | ((modules & WORKSPACE) - {package})
    return keys, {PIP_ONLY[m] for m in modules if m in PIP_ONLY}


@pytest.mark.parametrize("package", PACKAGES)
def test_manifest_declares_what_the_code_imports(package):
    declared, pip_only = manifest(package)
    code = sorted((SRC / package / package).glob("*.py")) + sorted((SRC / package / "launch").glob("*.py"))
    tests = sorted((SRC / package / "test").glob("*.py"))
    run_keys, run_pip = needed(imports(code), package)
    test_keys, test_pip = needed(imports(tests), package)
    exec_keys = declared["exec_depend"] | declared["depend"]
    assert run_keys - exec_keys == set(), "run-time imports without an exec_depend"
    assert exec_keys - run_keys - LAUNCH_TOOLING == set(), "exec_depends the code does not import"
    assert test_keys - exec_keys - declared["test_depend"] == set(), "test imports without a test_depend"
    assert (run_pip | test_pip) - pip_only == set(), "pip packages missing from the pip-only comments"
    assert not any(k.startswith("python3-") and k not in APT_KEYS.values() for k in exec_keys | declared["test_depend"]), \
        "a python3-* rosdep key for a package the onboard image takes from pip"


@pytest.mark.parametrize("package", [p for p in PACKAGES if any((SRC / p / "launch").glob("*.launch.py"))])
def test_launch_files_have_their_tooling_declared(package):
    declared, _ = manifest(package)
    assert LAUNCH_TOOLING <= declared["exec_depend"]


def workspace_dependencies(package: str) -> set[str]:
    """The workspace packages this one's code needs (exec_depend, depend), test-only ones left out."""
    declared, _ = manifest(package)
    return (declared["exec_depend"] | declared["depend"]) & WORKSPACE


def test_no_package_imports_upwards_and_there_is_no_cycle():
    """Bring-up sits on top: it may use the controller, teleop and recording; none of them, nor the bridges and the
    shared ROS layer below them, uses bring-up or a sibling. The run-time graph has no cycle."""
    layer = {"impaired_loco_interfaces": 0, "impaired_loco_ros": 1, "go1_sim_bridge": 2, "go1_hw_bridge": 2,
             "impaired_loco_controller": 2, "impaired_loco_teleop": 2, "impaired_loco_recording": 2,
             "impaired_loco_bringup": 3}
    assert set(PACKAGES) <= set(layer), "a new package: give it its layer here"
    for package in PACKAGES:
        upwards = {d for d in workspace_dependencies(package) if layer[d] >= layer[package]}
        assert upwards == set(), f"{package} depends on its own layer or above: {sorted(upwards)}"
