"""One configuration of truth: bringup.launch.py, the CLI's `bringup` and docker/compose.yaml start the same nodes
with the same parameter files and overrides.

The pip world has no `launch`: the launch file is run here against small stand-ins for the few launch and
launch_ros names it uses, which record what it asks for; a full install also builds it for real
(test_launch_files.py). Each launched node is turned into the command line `ros2 launch` would run and
compared with the CLI's (processes.NodeSpec.command).
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import sys
import types
from pathlib import Path

import pytest
import yaml

from impaired_loco_bringup import cli
from impaired_loco_bringup.processes import REALTIME_PRIORITY, executable_path, format_param

LAUNCH_FILE = Path(__file__).resolve().parent.parent / "launch" / "bringup.launch.py"
REPO_ROOT = Path(__file__).resolve().parents[4]
COMPOSE = REPO_ROOT / "docker" / "compose.yaml"


class Recorded:
    """A stand-in launch entity: keeps its constructor's arguments."""

    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration(Recorded):
    def perform(self, context: dict[str, str]) -> str:
        return context[self.args[0]]


def stand_in_modules() -> dict[str, types.ModuleType]:
    modules = {name: types.ModuleType(name) for name in
               ("launch", "launch.actions", "launch.event_handlers", "launch.substitutions", "launch_ros",
                "launch_ros.actions")}
    modules["launch"].LaunchDescription = Recorded
    modules["launch.actions"].DeclareLaunchArgument = Recorded
    modules["launch.actions"].OpaqueFunction = Recorded
    modules["launch.actions"].RegisterEventHandler = Recorded
    modules["launch.actions"].SetEnvironmentVariable = Recorded
    modules["launch.event_handlers"].OnProcessExit = Recorded
    modules["launch.substitutions"].LaunchConfiguration = LaunchConfiguration
    modules["launch_ros.actions"].Node = Recorded
    return modules


@pytest.fixture
def launch_file(monkeypatch):
    for name, module in stand_in_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("bringup_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    (entities,) = description.args
    declared = {e.args[0]: e.kwargs["default_value"] for e in entities if "default_value" in e.kwargs}
    (opaque,) = [e for e in entities if "function" in e.kwargs]
    # The CLI's launcher sets field checks for every node (processes.isolated_env); so does the launch file.
    assert [e.args for e in entities if len(e.args) == 2] == [("ROS_PYTHON_CHECK_FIELDS", "1")]
    return declared, opaque.kwargs["function"]


def launched_command(node: Recorded) -> list[str]:
    """The command line `ros2 launch` runs for a launch_ros Node with these arguments."""
    kw = node.kwargs
    cmd = ([*kw["prefix"].split()] if kw.get("prefix") else []) + [str(executable_path(kw["package"], kw["executable"]))]
    cmd += kw.get("arguments", [])
    ros_args: list[str] = []
    for entry in kw.get("parameters", []):
        if isinstance(entry, dict):
            ros_args += [a for key, value in entry.items() for a in ("-p", f"{key}:={format_param(value)}")]
        else:
            ros_args += ["--params-file", entry]
    return cmd + (["--ros-args", *ros_args] if ros_args else [])


CASES = {
    "defaults": ({}, ["bringup"]),
    "autostart, other policy, no realtime": (
        {"autostart": "true", "policy": "go1_baseline", "realtime": "false"},
        ["bringup", "--autostart", "--policy", "go1_baseline", "--no-realtime"]),
    "no recorder": ({"record": "false"}, ["bringup", "--no-record"]),
    "output dir": ({"output_dir": "bags/t1"}, ["bringup", "--out", "bags/t1"]),
}


@pytest.mark.parametrize("realtime_allowed", [True, False], ids=["rt-allowed", "rt-refused"])
@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_launch_file_starts_what_the_cli_starts(launch_file, case, realtime_allowed, monkeypatch):
    monkeypatch.setattr(cli, "realtime_available", lambda: realtime_allowed)
    declared, nodes = launch_file
    overrides, argv = CASES[case]
    entities = nodes({**declared, **overrides})
    started = [e for e in entities if "package" in e.kwargs]
    launched = [launched_command(n) for n in started]
    expected = [s.command() for s in cli.bringup_specs(cli.parser().parse_args(argv))]
    assert launched == expected
    # Each node's exit is watched (a node that exits mid-trial stops the others, as the CLI's bringup does).
    watched = [e.args[0].kwargs["target_action"] for e in entities if e not in started]
    assert watched == started


def test_launch_defaults_are_the_cli_defaults(launch_file):
    declared, _ = launch_file
    defaults = cli.parser().parse_args(["bringup"])
    assert declared == {"policy": defaults.policy, "autostart": "false", "record": "true", "output_dir": "",
                        "realtime": "true"}


def test_the_cli_gives_the_policy_node_the_realtime_priority_it_gives_the_sim_bridge(monkeypatch):
    monkeypatch.setattr(cli, "realtime_available", lambda: True)
    by_executable = {s.executable: s for s in cli.bringup_specs(cli.parser().parse_args(["bringup"]))}
    sim, policy = by_executable["sim_bridge_node"], by_executable["policy_node"]
    assert sim.realtime_priority == policy.params["realtime_priority"] == REALTIME_PRIORITY


def interpolate(value: str, env: dict[str, str]) -> str:
    """Compose's ${VAR:-default} and ${VAR}."""
    return re.sub(r"\$\{(\w+)(?::-([^}]*))?\}", lambda m: env.get(m[1]) or (m[2] or ""), value)


def compose_commands(env: dict[str, str] | None = None) -> dict[str, list[str]]:
    services = yaml.safe_load(COMPOSE.read_text())["services"]
    return {name: [interpolate(str(a), env or {}) for a in s["command"]] for name, s in services.items()}


def relative_to_repo(cmd: list[str]) -> list[str]:
    """A CLI command line with the workspace's absolute paths as compose writes them (from working_dir)."""
    return [str(Path(a).relative_to(REPO_ROOT)) if a.startswith(str(REPO_ROOT)) else a for a in cmd]


def test_compose_starts_what_the_cli_starts(monkeypatch):
    """The sim profile is the CLI's bringup with real time allowed (the containers have the rtprio limit)."""
    monkeypatch.setattr(cli, "realtime_available", lambda: True)
    specs = cli.bringup_specs(argparse.Namespace(policy="go1_fault_aware", autostart=False, record=True, out=None,
                                                 realtime=True))
    commands = compose_commands()
    by_executable = {"sim_bridge_node": "sim", "fault_manager": "fault_manager", "policy_node": "policy",
                     "trial_recorder": "recorder", "tf_publisher": "tf"}
    for spec in specs:
        assert commands[by_executable[spec.executable]] == relative_to_repo(spec.command()), spec.executable


def test_compose_runs_executables_directly_one_image_built_once():
    data = yaml.safe_load(COMPOSE.read_text())
    services = data["services"]
    built = [name for name, s in services.items() if "build" in s]
    assert built == ["policy"]
    for name, service in services.items():
        assert service["image"] == services["policy"]["image"]
        assert service["command"][0] not in ("ros2", "bash", "sh"), name
        assert service["network_mode"] == "host" and service["ipc"] == "host"
        assert "SYS_NICE" in service["cap_add"] and service["ulimits"]["rtprio"] == 99
        assert {"ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"} <= set(service["environment"])
        assert service["stop_signal"] == "SIGTERM"
    assert {"robot"} == set(services["hw_bridge"]["profiles"]) and {"sim"} == set(services["sim"]["profiles"])
