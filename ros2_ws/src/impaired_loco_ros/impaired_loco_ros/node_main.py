"""One main() lifecycle for the stack's nodes: init, build, spin, and a clean way out on every path.

SIGINT and SIGTERM end the spin with the ROS context still up, so that the node's close() can still log and
publish (the bridges' last damping command, the recorder's message counts, the video's file); rclpy's own
handlers would shut the context down first. A startup or runtime error the node raises on purpose is one FATAL
line naming what to fix, exit code 1, no traceback: an operator needs the reason, not the stack.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable
from types import FrameType
from typing import TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from impaired_loco_ros.discovery import udp_instead_of_localhost

SPIN_TIMEOUT = 0.1  # s: how soon the spin sees a stop signal
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

NodeT = TypeVar("NodeT", bound=Node)


class StartupError(RuntimeError):
    """The node cannot start (bad parameters, a missing file, no display); the message says why and what to do."""


def run_node(
    name: str,
    factory: Callable[[], NodeT],
    args: list[str] | None = None,
    errors: tuple[type[Exception], ...] = (StartupError,),
) -> int:
    """Build the node with `factory` and spin it until SIGINT, SIGTERM or an external shutdown.

    The node's close(), if it defines one, runs before it is destroyed, on every way out. An exception of a type
    in `errors` is logged as one FATAL line ("cannot start: ..." while building, "stopped: ..." later) and gives
    exit code 1. Returns the process exit code.
    """
    # Before the first participant reads them: LOCALHOST from the shell becomes host-only discovery over UDP alone.
    os.environ.update(udp_instead_of_localhost(os.environ))
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    for sig in STOP_SIGNALS:
        signal.signal(sig, on_signal)
    logger = rclpy.logging.get_logger(name)
    node: NodeT | None = None
    code = 0
    try:
        try:
            node = factory()
        except errors as exc:
            logger.fatal(f"cannot start: {exc}")
            return 1
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT)
    except errors as exc:
        logger.fatal(f"stopped: {exc}")
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
