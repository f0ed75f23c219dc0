"""The sim bridge's log under bad /joint_commands alternating with valid ones: one line a second per kind.

Issue 25: 150 NaN commands alternating with valid ones gave 3 'refused' lines and 148 'valid /joint_commands again'
lines. The node runs in this process on a private context; _take_command is what the subscription calls for a command
from the publisher followed.
"""

from __future__ import annotations

import math
import time

import numpy as np
import rclpy
from impaired_loco_interfaces.msg import JointCommand
from rclpy.context import Context
from rclpy.signals import SignalHandlerOptions

from impaired_loco import robot_spec as spec
from go1_sim_bridge.sim_bridge_node import SimBridgeNode


class Lines:
    """A logger that keeps what it is asked to log."""

    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, text: str, **_kwargs) -> None:
        self.lines.append(("info", text))

    def warning(self, text: str, **_kwargs) -> None:
        self.lines.append(("warning", text))

    def error(self, text: str, **_kwargs) -> None:
        self.lines.append(("error", text))


def command(q: np.ndarray) -> JointCommand:
    msg = JointCommand()
    msg.q, msg.dq = q, np.zeros(spec.NUM_JOINTS)
    msg.kp, msg.kd = np.full(spec.NUM_JOINTS, spec.STAND_KP), np.full(spec.NUM_JOINTS, spec.STAND_KD)
    msg.tau = np.zeros(spec.NUM_JOINTS)
    return msg


def test_alternating_bad_and_valid_commands_log_at_most_once_a_second_each():
    context = Context()
    rclpy.init(context=context, domain_id=0, signal_handler_options=SignalHandlerOptions.NO)
    node = SimBridgeNode(context=context)
    try:
        log = Lines()
        node.get_logger = lambda: log
        bad = command(np.full(spec.NUM_JOINTS, math.nan))
        good = command(spec.DEFAULT_JOINT_POS.copy())
        start = time.monotonic()
        for _ in range(150):
            node._take_command(bad)
            node._take_command(good)
        seconds = time.monotonic() - start
        refused = [t for _, t in log.lines if t.startswith("refused /joint_commands [invalid_commands]")]
        recovered = [t for _, t in log.lines if t.startswith("valid /joint_commands again")]
        # One line at the first occurrence, then at most one per second of the burst.
        allowed = 1 + math.floor(seconds)
        assert 1 <= len(refused) <= allowed and 1 <= len(recovered) <= allowed, log.lines
        assert node._refusals.totals["invalid_commands"] == node._refusals.recoveries["invalid_commands"] == 150
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
