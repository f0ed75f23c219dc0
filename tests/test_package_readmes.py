"""Each ROS package's README documents its parameters as its config files hold them, so the two cannot drift.

A package README (`ros2_ws/src/<pkg>/README.md`, the reference for that package as ROS packages keep one) gives
each parameter file under a heading that names it (`config/policy_node.yaml`), with one table row per parameter:
the name in backticks in the first column, the value in backticks in the second, e.g.

    | parameter | default | meaning |
    |---|---|---|
    | `udp.robot_ip` | `192.168.123.10` | the motor-control board |

Nested YAML groups are written with dots, as `--ros-args -p` takes them. Every parameter of the file must have a
row with the same value, and no row may name a parameter the file lacks. The README also names every executable
of the package's `setup.py`.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
import yaml

from impaired_loco_ros.parameters import dotted_names

SRC = Path(__file__).resolve().parents[1] / "ros2_ws" / "src"
PACKAGES = sorted(p for p in SRC.iterdir() if (p / "package.xml").is_file())

HEADING = re.compile(r"^(#{1,6})\s+(.*)$")
CONFIG_NAME = re.compile(r"config/([\w./-]+\.yaml)")
CODE = re.compile(r"`([^`]*)`")
CONSOLE_SCRIPT = re.compile(r"""["']\s*([\w-]+)\s*=\s*[\w.]+:\w+\s*["']""")


def parameter_files(package: Path) -> list[Path]:
    """The package's ROS parameter files: YAML under config/ with a `ros__parameters` block (not joystick maps)."""
    files = []
    for path in sorted((package / "config").rglob("*.yaml")) if (package / "config").is_dir() else []:
        data = yaml.safe_load(path.read_text())
        if isinstance(data, dict) and any(isinstance(v, dict) and "ros__parameters" in v for v in data.values()):
            files.append(path)
    return files


def yaml_parameters(path: Path) -> dict[str, Any]:
    data = yaml.safe_load(path.read_text())
    flat: dict[str, Any] = {}
    for node in data.values():
        flat.update(dotted_names(node["ros__parameters"]))
    return flat


def documented_parameters(readme: str) -> dict[str, dict[str, str]]:
    """{config file name: {parameter: value cell}} from the tables under the headings that name a config file.

    A heading naming `config/<file>.yaml` opens that file's tables; any other heading closes them (code blocks,
    whose `#` lines are comments, are skipped). In a table
    whose header's first cell is `parameter`, each row's first backticked name is a parameter and its second
    cell holds the value in backticks.
    """
    tables: dict[str, dict[str, str]] = {}
    current: str | None = None
    in_parameter_table = False
    in_code = False
    for line in readme.splitlines():
        if line.lstrip().startswith("```"):
            in_code = not in_code
            continue
        if in_code:
            continue
        heading = HEADING.match(line)
        if heading:
            named = CONFIG_NAME.search(heading.group(2))
            current = named.group(1) if named else None
            in_parameter_table = False
            if current is not None:
                tables.setdefault(current, {})
            continue
        if current is None or not line.startswith("|"):
            in_parameter_table = in_parameter_table and line.startswith("|")
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[0].lower() == "parameter":
            in_parameter_table = True
            continue
        if not in_parameter_table or set(cells[0]) <= set("-: "):
            continue
        names = CODE.findall(cells[0])
        assert len(names) == 1, f"one parameter per row in {current}'s table: {line!r}"
        assert names[0] not in tables[current], f"{names[0]} documented twice for {current}"
        tables[current][names[0]] = cells[1]
    return tables


def same_value(documented: Any, actual: Any) -> bool:
    """Equal and of the same YAML type: `1` for a double, or `1` for `true`, would be a different parameter."""
    return type(documented) is type(actual) and documented == actual


def test_every_ros_package_has_a_readme() -> None:
    missing = [p.name for p in PACKAGES if not (p / "README.md").is_file()]
    assert not missing, f"packages without a README.md: {missing}"


@pytest.mark.parametrize("package", PACKAGES, ids=lambda p: p.name)
def test_readme_parameter_tables_match_the_config_files(package: Path) -> None:
    files = parameter_files(package)
    if not files:
        pytest.skip(f"{package.name} has no parameter files")
    readme = package / "README.md"
    assert readme.is_file(), f"{package.name} has no README.md"
    documented = documented_parameters(readme.read_text())
    config_dir = package / "config"
    for path in files:
        name = str(path.relative_to(config_dir))
        assert name in documented, f"{package.name}/README.md has no section naming config/{name}"
        actual = yaml_parameters(path)
        rows = documented[name]
        undocumented = sorted(set(actual) - set(rows))
        unknown = sorted(set(rows) - set(actual))
        assert not undocumented, f"config/{name} parameters missing from {package.name}/README.md: {undocumented}"
        assert not unknown, f"{package.name}/README.md documents parameters config/{name} lacks: {unknown}"
        for param, cell in rows.items():
            values = CODE.findall(cell)
            assert len(values) == 1, f"{package.name}/README.md {param}: value {cell!r} is not one `value`"
            value = yaml.safe_load(values[0]) if values[0] != "" else ""
            assert same_value(value, actual[param]), (
                f"{package.name}/README.md says {param} = {values[0]}, config/{name} has {actual[param]!r}")
    stale = sorted(set(documented) - {str(p.relative_to(config_dir)) for p in files})
    assert not stale, f"{package.name}/README.md names config files that are not there: {stale}"


@pytest.mark.parametrize("package", PACKAGES, ids=lambda p: p.name)
def test_readme_names_every_executable(package: Path) -> None:
    setup = package / "setup.py"
    if not setup.is_file():
        pytest.skip(f"{package.name} has no setup.py")
    scripts = CONSOLE_SCRIPT.findall(setup.read_text())
    assert (package / "README.md").is_file(), f"{package.name} has no README.md"
    readme = (package / "README.md").read_text()
    missing = [s for s in scripts if f"`{s}`" not in readme]
    assert not missing, f"{package.name}/README.md does not name the executables {missing}"


def test_the_parser_reads_a_table() -> None:
    readme = """# pkg
## node (`config/node.yaml`)
| parameter | default | meaning |
|---|---|---|
| `a.b` | `[x, y]` | a list |
| `rate` | `20.0` | Hz |
## Usage
| parameter | default |
|---|---|
| `ignored` | `1` |
## other (`config/other.yaml`)
```bash
# a comment, not a heading
```
| parameter | default |
|---|---|
| `kept` | `""` |
"""
    assert documented_parameters(readme) == {
        "node.yaml": {"a.b": "`[x, y]`", "rate": "`20.0`"}, "other.yaml": {"kept": '`""`'}}
    assert same_value(20.0, 20.0) and not same_value(20, 20.0) and not same_value(1, True)
