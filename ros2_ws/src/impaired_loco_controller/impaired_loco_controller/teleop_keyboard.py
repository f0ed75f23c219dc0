"""teleop_keyboard: drive the robot from a terminal; publishes /cmd_vel (geometry_msgs/Twist) at 10 Hz.

The terminal is put into non-canonical, no-echo mode with termios (one key at a time, no Enter) and is
restored on every way out: x, Ctrl-C, Ctrl-D, SIGTERM, or an error.
"""

from __future__ import annotations

import dataclasses
import os
import select
import sys
import termios
import time

import rclpy
from geometry_msgs.msg import Twist
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from impaired_loco_controller.teleop import TeleopConfig, TeleopState

CMD_VEL_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10)


class RawTerminal:
    """Context manager: stdin delivers single key presses without echo; the old settings come back on exit."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self._saved: list | None = None

    def __enter__(self) -> "RawTerminal":
        self._saved = termios.tcgetattr(self.fd)
        mode = termios.tcgetattr(self.fd)
        # lflag: no line buffering, no echo, but ISIG stays on so Ctrl-C still raises KeyboardInterrupt.
        mode[3] &= ~(termios.ICANON | termios.ECHO)
        mode[6][termios.VMIN] = 0
        mode[6][termios.VTIME] = 0
        termios.tcsetattr(self.fd, termios.TCSANOW, mode)
        return self

    def __exit__(self, *exc) -> None:
        if self._saved is not None:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)

    def read_keys(self, timeout: float) -> str:
        """Keys typed within `timeout` s (possibly none)."""
        ready, _, _ = select.select([self.fd], [], [], max(timeout, 0.0))
        return os.read(self.fd, 32).decode(errors="ignore") if ready else ""


class TeleopNode(Node):
    def __init__(self) -> None:
        super().__init__("teleop_keyboard")
        for name, default in dataclasses.asdict(TeleopConfig()).items():
            self.declare_parameter(name, default)
        self.config = TeleopConfig(**{n: self.get_parameter(n).value for n in dataclasses.asdict(TeleopConfig())})
        problems = self.config.problems()
        if problems:
            raise ValueError("invalid parameters: " + "; ".join(problems))
        self.state = TeleopState(self.config)
        self._pub = self.create_publisher(Twist, "/cmd_vel", CMD_VEL_QOS)

    def publish(self) -> None:
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = (float(v) for v in self.state.command)
        self._pub.publish(msg)


def run(node: TeleopNode, terminal: RawTerminal) -> None:
    period = 1.0 / node.config.rate
    next_publish = time.monotonic()
    out = sys.stdout
    out.write(node.state.status_line())
    out.flush()
    while not node.state.quit and rclpy.ok():
        for key in terminal.read_keys(next_publish - time.monotonic()):
            node.state.press(key)
        if time.monotonic() >= next_publish:
            node.publish()
            next_publish += period
        out.write("\r\x1b[K" + node.state.status_line())
        out.flush()
    if rclpy.ok():
        node.publish()  # zero after x: the robot stops now, not when the policy node's timeout runs out


def main(args: list[str] | None = None) -> int:
    if not sys.stdin.isatty():
        print("teleop_keyboard: stdin is not a terminal; run it in an interactive terminal "
              "(to send a fixed command from a script: python -m impaired_loco_controller.cli cmd VX VY YAW)",
              file=sys.stderr)
        return 2
    rclpy.init(args=args)
    node: TeleopNode | None = None
    code = 0
    try:
        node = TeleopNode()
        with RawTerminal(sys.stdin.fileno()) as terminal:
            run(node, terminal)
    except ValueError as exc:
        print(f"teleop_keyboard: {exc}", file=sys.stderr)
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        sys.stdout.write("\n")
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
