"""Parameters of hw_bridge_node: one typed default per knob, grouped by the layer that reads it. No ROS.

ROS parameter names are `<section>.<field>` (`safety.torque_limit_scale`), plus the top-level `transport`.
config/hw_bridge.yaml carries the same defaults with a comment each; a test keeps the two equal. Every value
is read at start-up; the node refuses changes while it runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from impaired_loco.joystick import MAX_BUTTONS
from impaired_loco.plausibility import PlausibilityConfig

from go1_hw_bridge import remote
from go1_hw_bridge.errors import ConfigError
from go1_hw_bridge.loop import LoopConfig
from go1_hw_bridge.safety import SafetyConfig
from go1_hw_bridge.supervisor import SupervisorConfig
from go1_hw_bridge.transport_can import CanConfig
from go1_hw_bridge.transport_udp import UdpConfig

TRANSPORTS: tuple[str, ...] = ("udp", "can")
# Who may release a latched e-stop. The network may latch one, but releasing it needs the operator's own device:
# the Go1 remote (its chord arrives inside LowState, not over DDS) or a console on the robot's computer (a Unix
# socket DDS peers cannot reach). "service" (/estop_reset from any node on the graph) is for simulation and tests.
AUTHORITIES: tuple[str, ...] = ("remote", "console", "service")


@dataclass(frozen=True)
class InputsConfig:
    """Who the bridge takes its inputs from besides /joint_commands (the supervisor's one command source)."""

    faults_source: str = "/fault_manager"  # the one node whose /faults are applied (fully qualified name)
    estop_reset_authority: tuple[str, ...] = ("console",)  # any of AUTHORITIES
    console_socket: str = ""  # Unix socket of the console; "" = go1_hw_bridge.console.default_socket_path
    reset_chord: tuple[str, ...] = ("L2", "select")  # remote buttons held alone to release the e-stop
    reset_hold: float = 1.0  # s the chord must be held
    estop_chord: tuple[str, ...] = ("L2", "B")  # remote buttons that latch the e-stop at once

    def problems(self) -> list[str]:
        out = []
        if not self.faults_source.startswith("/"):
            out.append(f"faults_source must be a fully qualified node name (/fault_manager), got "
                       f"'{self.faults_source}'")
        unknown = sorted(set(self.estop_reset_authority) - set(AUTHORITIES))
        if unknown or not self.estop_reset_authority:
            out.append(f"estop_reset_authority must name one or more of {', '.join(AUTHORITIES)}, "
                       f"got {list(self.estop_reset_authority)}")
        chord = frozenset(self.reset_chord)
        if (not chord <= set(remote.BUTTON_NAMES) or len(chord) < 2
                or remote.frame_problem(remote.encode(remote.RemoteState(buttons=chord))) is not None):
            out.append(f"reset_chord must be 2 to {MAX_BUTTONS} remote buttons that can be held together "
                       f"({', '.join(remote.BUTTON_NAMES)}), got {list(self.reset_chord)}")
        estop = frozenset(self.estop_chord)
        if estop and (not estop <= set(remote.BUTTON_NAMES) or len(estop) < 2 or estop <= chord):
            out.append(f"estop_chord must be empty or 2 or more remote buttons, not all within reset_chord, got "
                       f"{list(self.estop_chord)}")
        if not (math.isfinite(self.reset_hold) and 0.2 <= self.reset_hold <= 10.0):
            out.append(f"reset_hold must be 0.2 to 10 s (long enough not to be an accident), got {self.reset_hold}")
        return out


@dataclass(frozen=True)
class HwBridgeConfig:
    transport: str = "udp"
    udp: UdpConfig = field(default_factory=UdpConfig)
    can: CanConfig = field(default_factory=CanConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    plausibility: PlausibilityConfig = field(default_factory=PlausibilityConfig)
    inputs: InputsConfig = field(default_factory=InputsConfig)

    def problems(self) -> list[str]:
        out = [] if self.transport in TRANSPORTS else [
            f"transport must be one of {', '.join(TRANSPORTS)}, got '{self.transport}'"
        ]
        # Only the transport in use is validated: a udp robot need not carry a valid CAN layout.
        sections = ["safety", "supervisor", "loop", "plausibility", "inputs"] + (
            [self.transport] if self.transport in TRANSPORTS else [])
        for name in sections:
            out += [f"{name}: {p}" for p in getattr(self, name).problems()]
        if self.transport == "can" and "remote" in self.inputs.estop_reset_authority:
            out.append("inputs: estop_reset_authority 'remote' needs the udp transport (a CAN bus carries no remote): "
                       "use console")
        return out


SECTIONS: tuple[str, ...] = ("udp", "can", "safety", "supervisor", "loop", "plausibility", "inputs")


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
