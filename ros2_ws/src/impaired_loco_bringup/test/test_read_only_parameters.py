"""Every node's parameters are fixed at start-up: a foreign node's set_parameters is refused and changes nothing.

Each node runs in this process on its own rclpy context, on a private domain; a GraphClient (another context,
another DDS participant) plays the rogue node and sets every parameter the node declares, use_sim_time included,
through the node's set_parameters service, as `ros2 param set` would. Issue 25 found /policy_node
cmd_vel_timeout=1e6 (a 0.6 m/s command still in force 3 s after the last /cmd_vel), stand_duration=1e-6 and
use_sim_time (commands stamped 0 s), and /sim_bridge command_timeout=1e6 accepted.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from evdev import ecodes as e
from rclpy.node import Node

from impaired_loco_controller.controller import ControllerConfig
from impaired_loco_controller.fault_manager_node import FaultManagerConfig, FaultManagerNode
from impaired_loco_teleop.gamepad import AxisRange, write_recording
from impaired_loco_teleop.gamepad_node import GamepadConfig, GamepadNode
from impaired_loco_bringup.graph_client import GraphClient
from impaired_loco_teleop.joy_teleop import JoyTeleopConfig
from impaired_loco_teleop.joy_teleop_node import JoyTeleopNode
from impaired_loco_controller.policy_node import PolicyNode
from impaired_loco_teleop.teleop import TeleopConfig
from impaired_loco_teleop.teleop_keyboard import TeleopNode
from impaired_loco_bringup.tf_publisher_node import TfPublisherConfig, TfPublisherNode
from impaired_loco_recording.trial_recorder_node import TrialRecorderNode
from impaired_loco_ros.parameters import USE_SIM_TIME
from node_host import hosted

# What the issue's rogue set, beside a changed value of every other parameter.
ISSUE_VALUES = {"policy_node": {"cmd_vel_timeout": 1e6, "stand_duration": 1e-6},
                "sim_bridge": {"command_timeout": 1e6}}


def hostile(value: Any) -> Any:
    """A different value of the same type."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 7
    if isinstance(value, float):
        return 1e6
    return "rogue"


def assert_read_only(rogue: GraphClient, node: Node, declared: Iterable[str]) -> None:
    """Every declared parameter and use_sim_time refused from the rogue; the values read back unchanged."""
    name, declared = f"/{node.get_name()}", list(declared)
    before = rogue.get_parameters(name, [*declared, USE_SIM_TIME])
    attempt = {n: hostile(before[n]) for n in declared}
    attempt.update(ISSUE_VALUES.get(node.get_name(), {}))
    attempt[USE_SIM_TIME] = not before[USE_SIM_TIME]
    results = rogue.set_parameters(name, attempt)
    accepted = [n for n, r in zip(attempt, results) if r.successful]
    assert not accepted, f"{name} accepted {accepted} from a foreign node"
    reasons = dict(zip(attempt, (r.reason for r in results)))
    assert all("read-only" in reasons[n] for n in declared), reasons
    assert "start-up only" in reasons[USE_SIM_TIME]
    assert rogue.get_parameters(name, [*declared, USE_SIM_TIME]) == before
    # The clock did not switch: commands keep their wall-clock stamps (issue 25: stamped 0 s).
    assert not node.get_clock().ros_time_is_active and node.get_clock().now().nanoseconds > 0


def test_policy_node(graph):
    overrides = {"policy": "go1_fault_aware"}
    with hosted(PolicyNode, graph.domain_id, overrides) as node:
        config = dataclasses.replace(node.config)
        assert_read_only(graph, node, dataclasses.asdict(ControllerConfig()))
        assert node.config == config == ControllerConfig()
        # The behaviour the issue broke: a 0.6 m/s command is zero 3 s after it arrived (the 0.5 s timeout).
        commands = node.controller.commands
        commands.update(np.array([0.6, 0.0, 0.0]), 100.0)
        assert commands.current(100.4)[0] == pytest.approx(0.6)
        assert np.all(commands.current(103.0) == 0.0)
        assert node.controller.config.stand_duration == ControllerConfig.stand_duration


def test_sim_bridge(graph):
    from go1_sim_bridge.settings import SimBridgeConfig
    from go1_sim_bridge.sim_bridge_node import SimBridgeNode

    with hosted(SimBridgeNode, graph.domain_id, {}) as node:
        assert_read_only(graph, node, dataclasses.asdict(SimBridgeConfig()))
        assert node.config == SimBridgeConfig()
        assert node.sim.command_timeout == SimBridgeConfig.command_timeout


def test_fault_manager(graph):
    with hosted(FaultManagerNode, graph.domain_id, {}) as node:
        assert_read_only(graph, node, dataclasses.asdict(FaultManagerConfig()))
        assert node.config == FaultManagerConfig()


def test_trial_recorder(graph, tmp_path):
    bag = tmp_path / "bag"
    with hosted(TrialRecorderNode, graph.domain_id, {"output_dir": str(bag)}) as node:
        assert_read_only(graph, node, ["output_dir", "flush_period"])
        assert Path(node.bag.path) == bag


def test_tf_publisher(graph):
    with hosted(TfPublisherNode, graph.domain_id, {}) as node:
        assert_read_only(graph, node, dataclasses.asdict(TfPublisherConfig()))
        assert node.config == TfPublisherConfig()


def test_gamepad_node(graph, tmp_path):
    recording = tmp_path / "pad.jsonl"
    write_recording(recording, "Xbox pad", "xbox", {e.ABS_X: AxisRange(-32768, 32767)}, [])
    with hosted(GamepadNode, graph.domain_id, {"replay": str(recording)}) as node:
        config = dataclasses.replace(node.config)
        assert_read_only(graph, node, dataclasses.asdict(GamepadConfig()))
        assert node.config == config == GamepadConfig(replay=str(recording))


def test_teleop_keyboard(graph):
    with hosted(TeleopNode, graph.domain_id, {}) as node:
        assert_read_only(graph, node, dataclasses.asdict(TeleopConfig()))
        assert node.config == TeleopConfig()


def test_joy_teleop(graph):
    with hosted(JoyTeleopNode, graph.domain_id, {}) as node:
        assert_read_only(graph, node, dataclasses.asdict(JoyTeleopConfig()))
        assert node.config == JoyTeleopConfig()
