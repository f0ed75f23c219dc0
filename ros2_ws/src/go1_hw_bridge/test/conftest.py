"""Fixtures shared by the go1_hw_bridge tests."""

from __future__ import annotations

import socket
import sys
from pathlib import Path

import pytest

# The node-level tests share a rig module kept next to them (pytest runs with --import-mode=importlib).
sys.path.insert(0, str(Path(__file__).resolve().parent))


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 nobody is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def udp_ports() -> tuple[int, int]:
    """(robot_port, local_port) for one test."""
    robot = free_udp_port()
    local = free_udp_port()
    while local == robot:
        local = free_udp_port()
    return robot, local


@pytest.fixture
def rig(udp_ports):
    """A fake Go1, a probe node, `launch(*params)` for the bridge process and `publisher(*args)` for the command
    publisher's (hw_bridge_rig.BridgeRig); all cleaned up, and none of the processes may print a traceback."""
    from hw_bridge_rig import bridge_rig  # the node-level tests' rig: rclpy, which the unit tests do without

    with bridge_rig(udp_ports) as r:
        yield r.fake, r.probe, r.launch, r.publisher
