"""A node of the stack run in the test's process, on a context of its own, on the domain of a GraphClient.

The client (another context: another DDS participant) then talks to it over the graph as any other node would,
and the test can look at the node's insides.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions


@contextmanager
def hosted(factory: Callable[..., Node], domain_id: int, overrides: dict[str, Any] | None = None,
           executor: type[SingleThreadedExecutor | MultiThreadedExecutor] = SingleThreadedExecutor) -> Iterator[Node]:
    """The node built by `factory` (context=, parameter_overrides=) on `domain_id`, spun on a thread, then its
    close() (where it has one), destroyed and the context shut down."""
    context = Context()
    rclpy.init(context=context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    spinner = executor(context=context)
    thread = None
    try:
        node = factory(context=context,
                       parameter_overrides=[Parameter(n, value=v) for n, v in (overrides or {}).items()])
        spinner.add_node(node)

        def spin() -> None:
            try:
                spinner.spin()
            except ExternalShutdownException:
                pass

        thread = threading.Thread(target=spin, daemon=True)
        thread.start()
        yield node
    finally:
        spinner.shutdown(timeout_sec=1.0)
        if thread is not None:
            thread.join(timeout=2.0)
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown(context=context)
