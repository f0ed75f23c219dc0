"""Parameters of hw_bridge_node: one typed default per knob, grouped by the layer that reads it. No ROS.

ROS parameter names are `<section>.<field>` (`safety.torque_limit_scale`), plus the top-level `transport`.
config/hw_bridge.yaml carries the same defaults with a comment each; a test keeps the two equal. Every value
is read at start-up; the node refuses changes while it runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

from impaired_loco.plausibility import PlausibilityConfig

from go1_hw_bridge.errors import ConfigError
from go1_hw_bridge.loop import LoopConfig
from go1_hw_bridge.safety import SafetyConfig
from go1_hw_bridge.supervisor import SupervisorConfig
from go1_hw_bridge.transport_can import CanConfig
from go1_hw_bridge.transport_udp import UdpConfig

TRANSPORTS: tuple[str, ...] = ("udp", "can")


@dataclass(frozen=True)
class HwBridgeConfig:
    transport: str = "udp"
    udp: UdpConfig = field(default_factory=UdpConfig)
    can: CanConfig = field(default_factory=CanConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    plausibility: PlausibilityConfig = field(default_factory=PlausibilityConfig)

    def problems(self) -> list[str]:
        out = [] if self.transport in TRANSPORTS else [
            f"transport must be one of {', '.join(TRANSPORTS)}, got '{self.transport}'"
        ]
        # Only the transport in use is validated: a udp robot need not carry a valid CAN layout.
        sections = ["safety", "supervisor", "loop", "plausibility"] + ([self.transport] if self.transport in TRANSPORTS else [])
        for name in sections:
            out += [f"{name}: {p}" for p in getattr(self, name).problems()]
        return out


SECTIONS: tuple[str, ...] = ("udp", "can", "safety", "supervisor", "loop", "plausibility")


def _ros_value(value: Any) -> Any:
    # ROS parameters hold lists, not tuples.
    return list(value) if isinstance(value, tuple) else value


def defaults() -> dict[str, Any]:
    """Parameter name -> default, for every parameter the node declares."""
    base = HwBridgeConfig()
    out: dict[str, Any] = {"transport": base.transport}
    for section in SECTIONS:
        for f in fields(getattr(base, section)):
            out[f"{section}.{f.name}"] = _ros_value(getattr(getattr(base, section), f.name))
    return out


def from_parameters(values: dict[str, Any]) -> HwBridgeConfig:
    """Build the config from parameter values (missing names keep their defaults).

    Raises:
        ConfigError: an unknown name, or values that fail validation (all problems in one message).
    """
    known = defaults()
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ConfigError(f"unknown parameters: {', '.join(unknown)}")
    base = HwBridgeConfig()
    sections = {}
    for section in SECTIONS:
        current = getattr(base, section)
        updates = {}
        for f in fields(current):
            name = f"{section}.{f.name}"
            if name in values:
                default = getattr(current, f.name)
                updates[f.name] = tuple(values[name]) if isinstance(default, tuple) else values[name]
        sections[section] = replace(current, **updates)
    config = HwBridgeConfig(transport=values.get("transport", base.transport), **sections)
    problems = config.problems()
    if problems:
        raise ConfigError("invalid parameters: " + "; ".join(problems))
    return config
