"""teleop_keyboard: drive the robot from a terminal; publishes /cmd_vel (geometry_msgs/Twist) at 10 Hz.

The terminal is put into non-canonical, no-echo mode with termios (one key at a time, no Enter) and is
restored on every way out: x, Ctrl-C, Ctrl-D, SIGTERM, or an error; each of them sends a zero command last.
"""

from __future__ import annotations

import os
import select
import sys
import termios
import time
from collections.abc import Callable

import rclpy
from geometry_msgs.msg import Twist
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from impaired_loco_ros.interrupts import interrupt_on_signals
from impaired_loco_teleop.teleop import TeleopConfig, TeleopState
from impaired_loco_ros.parameters import declare_settings
from impaired_loco_ros.qos import RELIABLE_QOS

# s the zero command on the way out may take to be acknowledged by every /cmd_vel subscriber. Fast DDS acknowledges
# a reliable sample when the writer's next heartbeat asks for it (every 3 s), not when the reader gets it: one zero
# after 0.4 s of quiet was acknowledged 2.0-2.7 s later although it had arrived within milliseconds, and a limit of
# 1 s warned on every quit. Past this limit a subscriber has not taken it (a stopped or unreachable policy node).
STOP_ACK_TIMEOUT = 5.0
ACK_QUICK = 0.1  # s after which the wait is shown, so that the terminal does not look hung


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
    def __init__(self, **node_kwargs) -> None:
        """`node_kwargs` go to rclpy's Node (context, parameter_overrides: tests run the node in-process)."""
        super().__init__("teleop_keyboard", **node_kwargs)
        self.config = declare_settings(self, TeleopConfig)
        problems = self.config.problems()
        if problems:
            raise ValueError("invalid parameters: " + "; ".join(problems))
        self.state = TeleopState(self.config)
        self._pub = self.create_publisher(Twist, "/cmd_vel", RELIABLE_QOS)

    def publish(self) -> None:
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = (float(v) for v in self.state.command)
        self._pub.publish(msg)

    def wait_for_delivery(self, on_wait: Callable[[], None] = lambda: None) -> bool:
        """Whether every subscriber acknowledged what was published, within STOP_ACK_TIMEOUT: the last (zero)
        command must not die with this process in a send queue on a busy machine, nor be lost on a network
        without the retransmission this process would have sent. `on_wait` is called once the wait outlasts
        ACK_QUICK."""
        if self._pub.wait_for_all_acked(Duration(seconds=ACK_QUICK)):
            return True
        on_wait()
        return self._pub.wait_for_all_acked(Duration(seconds=STOP_ACK_TIMEOUT - ACK_QUICK))


def run(node: TeleopNode, terminal: RawTerminal) -> None:
    period = 1.0 / node.config.rate
    next_publish = time.monotonic()
    out = sys.stdout
    shown = node.state.status_line()
    out.write(shown)
    out.flush()
    while not node.state.quit:
        for key in terminal.read_keys(next_publish - time.monotonic()):
            node.state.press(key)
        if time.monotonic() >= next_publish:
            node.publish()
            next_publish += period
        line = node.state.status_line()
        if line != shown:  # redraw the one status line only when it changes
            out.write("\r\x1b[K" + line)
            out.flush()
            shown = line


def main(args: list[str] | None = None) -> int:
    if not sys.stdin.isatty():
        print("teleop_keyboard: stdin is not a terminal; run it in an interactive terminal "
              "(to send a fixed command from a script: python -m impaired_loco_bringup.cli cmd VX VY YAW)",
              file=sys.stderr)
        return 2
    # Our own handlers, not rclpy's: rclpy's shut the context down at once, and the zero command that stops
    # the robot could no longer go out. Ctrl-C and SIGTERM raise KeyboardInterrupt into the loop instead.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    interrupt_on_signals()
    node: TeleopNode | None = None
    code = 0
    try:
        node = TeleopNode()
        with RawTerminal(sys.stdin.fileno()) as terminal:
            run(node, terminal)
    except ValueError as exc:
        print(f"teleop_keyboard: {exc}", file=sys.stderr)
        code = 1
    except KeyboardInterrupt:
        pass
    finally:
        sys.stdout.write("\n")
        if node is not None:
            node.state.press("x")
            node.publish()  # zero on every way out: the robot stops now, not after the policy node's timeout
            waiting = (f"teleop_keyboard: zero command sent; waiting up to {STOP_ACK_TIMEOUT:g} s for the /cmd_vel "
                       "subscribers to acknowledge it")
            if not node.wait_for_delivery(lambda: print(waiting, flush=True)):
                print(f"teleop_keyboard: the zero command was not acknowledged within {STOP_ACK_TIMEOUT:g} s by every "
                      "/cmd_vel subscriber; a policy node that missed it stops on its /cmd_vel timeout",
                      file=sys.stderr)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
