"""The bridge's parameters: one set of defaults (code and config/sim_bridge.yaml agree), and validation."""

import dataclasses
from pathlib import Path

import pytest
import yaml

from go1_sim_bridge.settings import SimBridgeConfig

YAML = Path(__file__).resolve().parents[1] / "config" / "sim_bridge.yaml"


def test_yaml_carries_exactly_the_code_defaults():
    params = yaml.safe_load(YAML.read_text())["sim_bridge"]["ros__parameters"]
    assert params == dataclasses.asdict(SimBridgeConfig())


def test_defaults_are_valid():
    assert SimBridgeConfig().problems() == []


@pytest.mark.parametrize(
    "change, expected",
    [
        ({"model_variant": "fast"}, "model_variant must be one of full, training"),
        ({"initial_pose": "sitting"}, "initial_pose must be one of standing, lying"),
        ({"command_timeout": 0.0}, "command_timeout must be a positive number"),
        ({"command_timeout": float("nan")}, "command_timeout"),
        ({"realtime_factor": -1.0}, "realtime_factor"),
        ({"video_every_n_steps": 0}, "video_every_n_steps must be >= 1"),
        ({"min_solver_iterations": 0}, "min_solver_iterations"),
        ({"video_path": "out.mp4"}, "directory (PNG frames) or a .gif"),
    ],
)
def test_bad_values_are_named(change, expected):
    problems = dataclasses.replace(SimBridgeConfig(), **change).problems()
    assert any(expected in p for p in problems), problems
