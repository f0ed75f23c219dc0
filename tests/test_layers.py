"""The structure's one rule, checked on the sources: every import runs down the layers, never up or sideways.

    core (impaired_loco, without train) and the messages (impaired_loco_interfaces)
    training (impaired_loco.train)                 may import the core
    ROS glue (impaired_loco_ros)                   the core and the messages
    the stack's parts (both bridges, controller,   the core, the messages and the ROS glue; not each other, so a
      recording, teleop)                           change to one cannot break a sibling
    bring-up (impaired_loco_bringup)               any of the above

Only imports at absolute module level count (a module named in a string, a docstring or a command line is not an
import). The packages' tests may reach across, as they test how the parts work together.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
PARTS = ("go1_sim_bridge", "go1_hw_bridge", "impaired_loco_controller", "impaired_loco_recording",
         "impaired_loco_teleop")
LAYER = {"impaired_loco": 0, "impaired_loco_interfaces": 0, "impaired_loco.train": 1, "impaired_loco_ros": 2,
         **{part: 3 for part in PARTS}, "impaired_loco_bringup": 4}


def unit_of(module: str) -> str | None:
    """The layer unit a dotted module name belongs to, or None for a module outside the project."""
    if module == "impaired_loco.train" or module.startswith("impaired_loco.train."):
        return "impaired_loco.train"
    top = module.split(".")[0]
    return top if top in LAYER else None


def sources() -> list[tuple[str, Path]]:
    """(unit, file) for every module of the project that ships (not tests, not setup.py)."""
    out = [("impaired_loco.train" if "train" in f.relative_to(ROOT / "impaired_loco").parts[:1] else "impaired_loco",
            f) for f in (ROOT / "impaired_loco").rglob("*.py")]
    for package in [p for p in LAYER if p in PARTS or p.startswith("impaired_loco_")]:
        out += [(package, f) for f in (SRC / package / package).rglob("*.py")]
        out += [(package, f) for f in (SRC / package / "launch").glob("*.py")]
    return out


def imports(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
            # `from impaired_loco import train` names the training layer through the core's name
            out += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names
                    if node.module == "impaired_loco" and alias.name == "train"]
    return out


def violations(unit: str, path: Path) -> list[str]:
    bad, shown = [], path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    for line, module in imports(path):
        target = unit_of(module)
        if target is None or target == unit:
            continue
        if LAYER[target] >= LAYER[unit]:
            bad.append(f"{shown}:{line}: {unit} (layer {LAYER[unit]}) imports {module} "
                       f"({target}, layer {LAYER[target]})")
    return bad


def test_every_unit_has_sources() -> None:
    found = {unit for unit, _ in sources()}
    assert found == set(LAYER) - {"impaired_loco_interfaces"}  # messages only: generated, no Python of its own


def test_imports_run_down_the_layers() -> None:
    bad = [line for unit, path in sources() for line in violations(unit, path)]
    assert not bad, "imports that run up or sideways:\n" + "\n".join(bad)


@pytest.mark.parametrize(("unit", "source", "why"), [
    ("impaired_loco", "from impaired_loco_ros import qos\n", "up"),
    ("impaired_loco", "from impaired_loco import train\n", "up"),
    ("impaired_loco", "import impaired_loco.train.env\n", "up"),
    ("go1_hw_bridge", "from go1_sim_bridge.simulator import Simulator\n", "sideways"),
    ("impaired_loco_teleop", "from impaired_loco_bringup import cli\n", "up"),
])
def test_the_rule_sees_an_import_that_breaks_it(tmp_path: Path, unit: str, source: str, why: str) -> None:
    module = tmp_path / "module.py"
    module.write_text(source)
    assert len(violations(unit, module)) == 1, why


def test_the_rule_lets_down_imports_and_strings_pass(tmp_path: Path) -> None:
    module = tmp_path / "module.py"
    module.write_text('"""python -m impaired_loco.train.evaluate"""\nfrom impaired_loco import robot_spec\n'
                      "from impaired_loco_ros import qos\nimport numpy\n")
    assert violations("go1_hw_bridge", module) == []
