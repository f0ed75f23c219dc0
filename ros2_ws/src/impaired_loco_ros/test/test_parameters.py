"""declare_read_only: values from start-up are taken, every later change (use_sim_time included) is refused."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from impaired_loco_ros.parameters import USE_SIM_TIME, declare_read_only

DEFAULTS = {"timeout": 0.5, "gain": 20, "enabled": True, "name": "go1"}


@pytest.fixture
def context() -> Iterator[Context]:
    context = Context()
    rclpy.init(context=context, domain_id=0, signal_handler_options=SignalHandlerOptions.NO)
    yield context
    rclpy.try_shutdown(context=context)


def node_with(context: Context, **overrides) -> tuple[Node, dict]:
    node = Node("probe", context=context, parameter_overrides=[Parameter(n, value=v) for n, v in overrides.items()])
    return node, declare_read_only(node, DEFAULTS)


def test_start_up_values_are_taken(context):
    node, values = node_with(context, timeout=0.25, use_sim_time=True)
    try:
        assert values == {**DEFAULTS, "timeout": 0.25}
        # The simulation starts its nodes on sim time: that is a start-up value, and it holds.
        assert node.get_clock().ros_time_is_active
    finally:
        node.destroy_node()


@pytest.mark.parametrize("start_on_sim_time", [False, True])
def test_every_change_is_refused_and_the_clock_stays(context, start_on_sim_time):
    node, _ = node_with(context, use_sim_time=start_on_sim_time)
    try:
        changes = [Parameter("timeout", value=1e6), Parameter("gain", value=300), Parameter("enabled", value=False),
                   Parameter("name", value="rogue"), Parameter(USE_SIM_TIME, value=not start_on_sim_time)]
        results = node.set_parameters(changes)
        assert [r.successful for r in results] == [False] * len(changes)
        assert all("read-only" in r.reason for r in results[:-1])
        assert "start-up only" in results[-1].reason
        assert not node.set_parameters_atomically(changes).successful
        assert {n: node.get_parameter(n).value for n in DEFAULTS} == DEFAULTS
        assert node.get_parameter(USE_SIM_TIME).value is start_on_sim_time
        assert node.get_clock().ros_time_is_active is start_on_sim_time
        assert all(node.describe_parameter(n).read_only for n in DEFAULTS)
    finally:
        node.destroy_node()

