"""The sim bridge takes /joint_commands and /faults from one identified node each; others are refused and counted.

Issue 25 found the hardware bridge applying /faults from any publisher (a rogue held a joint at kp 300, then made
all 12 limp); the issue asks for one source per input at every bridge. The bridge runs in this process on its own
context; the publishers are nodes on other contexts (other DDS participants) on the same private domain, as other
processes would be (the `graph` fixture's: a domain no other test run on this host uses). What the bridge takes
is read where it hands it to the physics (loop.submit, sim.faults).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import pytest
import rclpy
from impaired_loco_interfaces.msg import FaultState, JointCommand
from impaired_loco_ros.qos import FAULTS_QOS, SENSOR_QOS
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from impaired_loco import robot_spec as spec
from go1_sim_bridge.sim_bridge_node import SimBridgeNode

FL_CALF = spec.resolve_joint("FL_calf").index


class Graph:
    """Nodes on their own contexts, one domain, spun together from this thread."""

    def __init__(self, domain: int) -> None:
        self.domain = domain
        self.contexts: list[Context] = []
        self.executors: list[SingleThreadedExecutor] = []
        self.nodes: list[Node] = []

    def add(self, factory: Callable[..., Node]) -> Node:
        context = Context()
        rclpy.init(context=context, domain_id=self.domain, signal_handler_options=SignalHandlerOptions.NO)
        node = factory(context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        self.contexts.append(context)
        self.executors.append(executor)
        self.nodes.append(node)
        return node

    def spin(self, seconds: float, until: Callable[[], bool] | None = None) -> bool:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            for executor in self.executors:
                executor.spin_once(timeout_sec=0.002)
            if until is not None and until():
                return True
        return until is None

    def close(self) -> None:
        for node in reversed(self.nodes):
            if isinstance(node, SimBridgeNode):
                node.close()
            node.destroy_node()
        for executor, context in zip(self.executors, self.contexts):
            executor.shutdown()
            rclpy.try_shutdown(context=context)


@contextmanager
def bridge_graph(domain: int) -> Iterator[tuple[Graph, SimBridgeNode, list[np.ndarray]]]:
    graph = Graph(domain)
    try:
        bridge = graph.add(lambda context: SimBridgeNode(context=context))
        taken: list[np.ndarray] = []  # the tau of every command handed to the physics
        submit = bridge.loop.submit

        def record(targets):
            taken.append(np.array(targets.tau))
            return submit(targets)

        bridge.loop.submit = record
        yield graph, bridge, taken
    finally:
        graph.close()


def publisher_node(name: str, msg_type, topic: str, qos):
    def make(context: Context) -> Node:
        node = Node(name, context=context)
        node.pub = node.create_publisher(msg_type, topic, qos)
        return node
    return make


def command(tau: float) -> JointCommand:
    msg = JointCommand()
    msg.tau = np.full(spec.NUM_JOINTS, tau)
    return msg


def faults(mode: int) -> FaultState:
    msg = FaultState()
    msg.mode[FL_CALF] = mode
    return msg


def publish_for(graph: Graph, seconds: float, *pairs: tuple[Node, object]) -> None:
    """Each (node, msg) published at 50 Hz, interleaved, for `seconds`."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        for node, msg in pairs:
            node.pub.publish(msg)
        graph.spin(0.02)


def matched(graph: Graph, *nodes: Node) -> bool:
    return graph.spin(10.0, lambda: all(n.pub.get_subscription_count() > 0 for n in nodes))


def test_a_rogue_beside_the_followed_publisher_drives_nothing(graph):
    with bridge_graph(graph.domain_id) as (net, bridge, taken):
        policy = net.add(publisher_node("policy_node", JointCommand, "/joint_commands", SENSOR_QOS))
        assert matched(net, policy)
        publish_for(net, 1.0, (policy, command(1.0)))
        assert taken and np.allclose(taken[-1], 1.0), "the first node publishing alone is followed"

        rogue = net.add(publisher_node("rogue", JointCommand, "/joint_commands", SENSOR_QOS))
        assert matched(net, rogue)
        taken.clear()
        publish_for(net, 1.0, (policy, command(1.0)), (rogue, command(-9.0)))
        # Their messages cannot be told apart while both publish: none is taken, the rogue's never.
        assert not any(np.allclose(t, -9.0) for t in taken), "a rogue's command reached the physics"
        totals = bridge._refusals.totals
        assert totals["several_publishers"] > 10, totals

        policy.destroy_publisher(policy.pub)  # only the rogue publishes now: still not followed
        assert net.spin(5.0, lambda: bridge.count_publishers("/joint_commands") == 1)
        publish_for(net, 0.5, (rogue, command(-9.0)))
        assert not any(np.allclose(t, -9.0) for t in taken)
        assert bridge._refusals.totals["foreign_publisher"] > 5, bridge._refusals.totals
        assert bridge._command_source.gate.expected == "/policy_node"


def test_faults_from_any_node_but_the_fault_manager_are_refused(graph):
    with bridge_graph(graph.domain_id) as (net, bridge, _):
        rogue = net.add(publisher_node("rogue", FaultState, "/faults", FAULTS_QOS))
        assert matched(net, rogue)
        publish_for(net, 1.0, (rogue, faults(FaultState.ZERO_TORQUE)))
        assert not np.any(bridge.sim.faults[0]), "a rogue's /faults reached the motors"
        assert bridge._fault_refusals.totals["foreign_publisher"] > 0, bridge._fault_refusals.totals

        rogue.destroy_publisher(rogue.pub)
        manager = net.add(publisher_node("fault_manager", FaultState, "/faults", FAULTS_QOS))
        assert matched(net, manager)
        assert net.spin(5.0, lambda: bridge.count_publishers("/faults") == 1)
        publish_for(net, 0.5, (manager, faults(FaultState.ZERO_TORQUE)))
        assert bridge.sim.faults[0][FL_CALF] == FaultState.ZERO_TORQUE, "the fault manager's fault was not taken"


@pytest.mark.parametrize("restarted_first", [False, True])
def test_a_restarted_fault_manager_is_the_same_source(graph, restarted_first):
    """A SIGKILLed fault manager's endpoint stays on the graph for its DDS lease (~20 s): the restart, under the
    same name, publishing beside that silent endpoint, is taken at once."""
    with bridge_graph(graph.domain_id) as (net, bridge, _):
        dead = net.add(publisher_node("fault_manager", FaultState, "/faults", FAULTS_QOS))
        assert matched(net, dead)
        if not restarted_first:  # the old one's fault is in force when it dies
            publish_for(net, 0.5, (dead, faults(FaultState.ZERO_TORQUE)))
            assert bridge.sim.faults[0][FL_CALF] == FaultState.ZERO_TORQUE
        restarted = net.add(publisher_node("fault_manager", FaultState, "/faults", FAULTS_QOS))
        assert matched(net, restarted)
        assert net.spin(5.0, lambda: bridge.count_publishers("/faults") == 2)
        wanted = FaultState.ZERO_TORQUE if restarted_first else 0
        publish_for(net, 1.0, (restarted, faults(wanted)))  # the fault manager repeats /faults at 2 Hz
        assert bridge.sim.faults[0][FL_CALF] == wanted, bridge._fault_refusals.totals
