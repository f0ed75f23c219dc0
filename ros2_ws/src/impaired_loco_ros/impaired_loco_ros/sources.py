"""One identified source per input topic: messages from any other publisher are refused, not mixed in.

Any node on the graph can publish on any topic; a rogue /faults publisher held a joint at kp 300, a rogue /joy
beside the idle remote drove the robot at 1.5 m/s. rclpy on Jazzy gives no publisher id with a message, so the
sender is identified from the graph: a message is taken only while the topic's one publisher is the node
followed, either configured (`expected`, a fully qualified node name) or, left empty, the first node seen
publishing alone (followed from then on, across its restarts). While several publish, their messages cannot be
told apart and none is taken. A writer numbers its messages 1, 2, 3, ...: a number that does not increase is
another writer's, which catches a newcomer at its first message, before the graph lists it.

`SourceGate` is the decision (no ROS, tested alone); `GraphSource` feeds it a node's graph and message info;
`NamedSource` is a GraphSource whose identity is the node's name (a node restarted after SIGKILL is the same source).
Node names are not authentication (a rogue may take the name): on an untrusted network use SROS2.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

Publisher = tuple[bytes, str]  # (endpoint GID, the node's fully qualified name)
UNLISTED = "unlisted"  # no publisher on the graph yet, or not its node: its data came before discovery said
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"  # what the graph names an endpoint whose node it has not discovered yet
FOREIGN = "foreign_publisher"  # the topic's one publisher is not the node followed
SEVERAL = "several_publishers"  # messages of several publishers cannot be told apart
GRAPH_CHECK_PERIOD = 0.005  # s between publisher counts (~25 us a query: not for every message of a flood)


def node_name(namespace: str, name: str) -> str:
    """Fully qualified node name: /name, /ns/name."""
    return f"{namespace.rstrip('/')}/{name}"


class SourceGate:
    """Decides, per message, whether it comes from the publisher followed on `topic`."""

    def __init__(self, topic: str, expected: str = "") -> None:
        self.topic = topic
        self.expected = expected  # "" until the first node seen publishing alone
        self.configured = bool(expected)
        self.last_seq: int | None = None

    def admit(self, publishers: Sequence[Publisher], seq: int | None = None) -> tuple[str, str] | None:
        """None to take the message, else (cause, why) to refuse it. `publishers`: the topic's publishers on the
        graph now; `seq`: the message's publication sequence number, when known (None: a re-check of one refused
        earlier, which must not move the sequence on)."""
        interleaved = seq is not None and self.last_seq is not None and seq <= self.last_seq
        if seq is not None:
            self.last_seq = seq
        names = sorted({name for _, name in publishers})
        if interleaved or len(publishers) > 1:
            return SEVERAL, (f"{len(publishers)} publishers on {self.topic} ({', '.join(names)}): their messages "
                             f"cannot be told apart; stop all but {self.expected or 'one'}")
        if not publishers or UNKNOWN_NODE in names[0]:
            return UNLISTED, (f"from a publisher whose node the graph does not list (yet); following "
                              f"{self.expected or 'the first node seen'}")
        if not self.expected:
            self.expected = names[0]
        if names[0] != self.expected:
            how = "configured" if self.configured else "the first seen"
            return FOREIGN, f"from {names[0]}, not from {self.expected} ({how}; only one source is followed)"
        return None


class GraphSource:
    """A node's SourceGate on `topic`, fed from its graph: the publishers are read when their count changes (at
    most every GRAPH_CHECK_PERIOD) and on `refresh()`, and at once when a sequence number jumps back."""

    def __init__(self, node, topic: str, expected: str = "", clock: Callable[[], float] = time.monotonic) -> None:
        self.node, self.gate, self._clock = node, SourceGate(topic, expected), clock
        self.publishers: list[Publisher] = []
        self._count = -1
        self._checked = -math.inf

    def refresh(self) -> None:
        infos = self.node.get_publishers_info_by_topic(self.gate.topic)
        self.publishers = [(bytes(i.endpoint_gid), node_name(i.node_namespace, i.node_name)) for i in infos]
        self._count = len(infos)
        self._checked = self._clock()

    def admit(self, info: dict | None) -> tuple[str, str] | None:
        """For a message received with rclpy's message `info`."""
        seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
        now = self._clock()
        back = seq is not None and self.gate.last_seq is not None and seq <= self.gate.last_seq
        if back or not self.publishers:
            self.refresh()
        elif now - self._checked >= GRAPH_CHECK_PERIOD:
            self._checked = now
            unknown = any(UNKNOWN_NODE in name for _, name in self.publishers)  # the count stays when it is named
            if unknown or self.node.count_publishers(self.gate.topic) != self._count:
                self.refresh()
        return self.gate.admit(self.publishers, seq)

    def recheck(self) -> tuple[str, str] | None:
        """Whether a message refused as UNLISTED would be taken now, from a fresh look at the graph."""
        self.refresh()
        return self.gate.admit(self.publishers)

    def describe(self) -> str:
        """The publishers for /diagnostics: 'node (gid)' each, or 'none'."""
        return ", ".join(f"{name} ({gid.hex()[:16]})" for gid, name in self.publishers) or "none"


class NamedSource(GraphSource):
    """A GraphSource whose identity is the node's name: a node SIGKILLed and restarted is the same source.

    A killed node's endpoint stays on the graph until its DDS lease runs out (~20 s measured, Fast DDS defaults:
    19.8 s twice), so the restarted fault manager's /faults would be refused for that long as a second publisher.
    Two live nodes of one name still interleave their sequence numbers, which the gate refuses (the restart's
    first message too, its numbers starting again at 1: the next one is taken).
    """

    def refresh(self) -> None:
        super().refresh()
        self.publishers = list({name: (gid, name) for gid, name in self.publishers}.values())
