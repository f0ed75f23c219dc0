"""A subscription that is taken when its owner asks, the newest message only, instead of once per message.

A callback on a node's executor costs about 0.2 ms of Python holding the GIL per message: a 5 kHz flood on such a
topic takes a whole core and starves the threads that share the GIL (the physics, the 500 Hz loop, the control
step). Where only the newest message matters (a command, a table of faults in force), the subscription lives on a
node of its own that no executor spins; DDS keeps the newest samples (the QoS depth) in C, without the GIL, and
`poll()` hands at most one to the callback. The owner calls `poll()` from a timer or its own loop, so a flood costs
it the DDS reception and one take per poll, whatever the flood's rate.
"""

from __future__ import annotations

from typing import Any, Callable

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile


class PolledTopic:
    """`topic` on a side node `<owner>_<suffix>` in the owner's context; `poll()` takes one message if there is one."""

    def __init__(self, owner: Node, suffix: str, msg_type: type, topic: str, callback: Callable[[Any], None],
                 qos: QoSProfile, raw: bool = False) -> None:
        self._node = Node(f"{owner.get_name()}_{suffix}", namespace=owner.get_namespace(), context=owner.context)
        self._node.create_subscription(msg_type, topic, callback, qos, raw=raw)
        self._executor = SingleThreadedExecutor(context=owner.context)
        self._executor.add_node(self._node)

    def poll(self) -> None:
        """Hand the next kept message (with depth 1, the newest), if any, to the callback, on this thread;
        never blocks."""
        self._executor.spin_once(timeout_sec=0.0)

    def close(self) -> None:
        self._executor.shutdown(timeout_sec=1.0)
        self._node.destroy_node()
