"""Parameters that only the node's own start-up sets: every node of the stack declares its parameters here.

Any node on the graph can call another's `set_parameters` service. A timeout, a gain, a limit or a clock changed
that way (a `cmd_vel_timeout` of 1e6 s keeps a dead teleop's last command in force; `use_sim_time` switched on
stamps every command 0 s) undoes a safety decision without a trace. So the values are fixed at start-up, from the
command line or the params file, and a later change is refused with a reason.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

USE_SIM_TIME = "use_sim_time"
Settings = TypeVar("Settings")
READ_ONLY_DESCRIPTION = "read at start-up only (--ros-args -p or the params file); a running node refuses changes"


def dotted_names(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A params file's nested groups (`ros__parameters: {a: {b: 1}}`) as the dotted names a node declares
    (`a.b`) -> value."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(dotted_names(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def declare_read_only(node: Node, defaults: Mapping[str, Any]) -> dict[str, Any]:
    """Declare each of `defaults` read-only and freeze `use_sim_time`; name -> value in force (the default, or
    what the command line or params file gave at start-up)."""
    for name, default in defaults.items():
        # One descriptor each: rclpy writes the parameter's name into the descriptor it is given.
        node.declare_parameter(name, default, ParameterDescriptor(read_only=True, description=READ_ONLY_DESCRIPTION))
    freeze_use_sim_time(node)
    return {name: node.get_parameter(name).value for name in defaults}


def declare_settings(node: Node, settings_type: type[Settings]) -> Settings:
    """Declare each field of the flat dataclass `settings_type` as a read-only parameter (the field's default is
    the parameter's) and build the settings from the values in force: a node's parameters are its settings'
    fields, in one place."""
    return settings_type(**declare_read_only(node, dataclasses.asdict(settings_type())))


def freeze_use_sim_time(node: Node) -> None:
    """Refuse any later change of rclpy's own `use_sim_time` (it may be set at start-up: the simulation uses it).

    rclpy declares it writable and switches the node's clock in an on-set callback of its own, registered when the
    node was built. rclpy runs the most recently added callback first and stops at the first refusal, so this one,
    added later, refuses before the clock is touched.
    """

    def refuse(params: list[Parameter]) -> SetParametersResult:
        if any(p.name == USE_SIM_TIME for p in params):
            return SetParametersResult(
                successful=False,
                reason=f"{USE_SIM_TIME} is read at start-up only: a clock switched at run time would stamp and time "
                       "everything on another clock; restart the node to change it")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(refuse)
