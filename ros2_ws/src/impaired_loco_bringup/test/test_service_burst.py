"""Every service request is answered under a burst: 50 callers at once on /inject_fault and on the policy node's.

Issue 25: of 12 simultaneous /inject_fault requests 1-2 were never answered nor applied, and nothing was logged:
the server's request queue kept rclpy's default 10 (services QoS). Each caller here is a client of its own (one
request each, as 50 operators' `ros2 service call` would be); the node runs in this process (node_host).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from impaired_loco_interfaces.srv import InjectFault
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode
from impaired_loco_controller.fault_manager_node import FaultManagerNode
from impaired_loco_bringup.graph_client import GraphClient, call_with_retries
from impaired_loco_controller.policy_node import PolicyNode
from impaired_loco_ros.qos import SERVICE_QOS
from node_host import hosted

CALLERS = 50
ANSWER_TIMEOUT = 30.0  # s for the whole burst; a 2-core machine under other tests' load answers in well under 5


def call(client, request, timeout: float = 5.0, attempts: int = 5):
    """One call, sent again after `timeout` without an answer (for a request that may be repeated)."""
    answer = call_with_retries(client, request, timeout, attempts)
    if answer is not None:
        return answer
    raise AssertionError(f"no answer to {request} in {attempts} attempts")


@contextmanager
def callers(graph: GraphClient) -> Iterator[Node]:
    """A node of its own on the client's context, spun on a thread, for the many clients of a burst."""
    node = Node("callers", context=graph.context)
    executor = SingleThreadedExecutor(context=graph.context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield node
    finally:
        executor.shutdown(timeout_sec=5.0)
        thread.join(timeout=5.0)
        node.destroy_node()


def burst(graph: GraphClient, srv_type: type, name: str, warm_up, requests: list) -> list:
    """Send every request at once, each from a client of its own; the responses (None where none came).

    Each client first has one `warm_up` request answered, one client at a time: FastDDS drops a response to a
    client whose response reader the server has not matched yet (after waiting 100 ms for it), a discovery race
    of brand-new clients that retrying callers cover (GraphClient.call's attempts) and not what this test is
    about. The clients keep SERVICE_QOS's depth too: with rclpy's default 10, 7-12 of 50 answers the server
    sent (it had handled all 50) never reached their caller. The burst then meets the server's queue alone.
    """
    with callers(graph) as node:
        clients = [node.create_client(srv_type, name, qos_profile=SERVICE_QOS) for _ in requests]
        for client in clients:
            assert client.wait_for_service(timeout_sec=20.0), f"{name} not available"
            call(client, warm_up)
        done = threading.Semaphore(0)
        futures = [client.call_async(request) for client, request in zip(clients, requests)]
        for future in futures:
            future.add_done_callback(lambda _f: done.release())
        for _ in futures:
            if not done.acquire(timeout=ANSWER_TIMEOUT):
                break
        return [f.result() if f.done() else None for f in futures]


def test_a_burst_of_inject_fault_requests_is_answered_and_applied(graph):
    joints = spec.JOINT_SHORT_NAMES
    requests = [InjectFault.Request(joint=joints[i % len(joints)], mode="zero_torque", duration=0.0)
                for i in range(CALLERS)]
    with hosted(FaultManagerNode, graph.domain_id) as node:
        responses = burst(graph, InjectFault, "/inject_fault", InjectFault.Request(joint="all", mode="clear"), requests)
        unanswered = [i for i, r in enumerate(responses) if r is None]
        assert not unanswered, f"{len(unanswered)} of {CALLERS} requests never answered"
        assert all(r.success for r in responses), [r.message for r in responses if not r.success]
        assert all(node.table.snapshot().mode == FaultMode.ZERO_TORQUE), node.table.describe()


@pytest.mark.parametrize("service", ["damp", "passive"])
def test_a_burst_of_policy_requests_is_answered(graph, service):
    with hosted(PolicyNode, graph.domain_id):
        responses = burst(graph, Trigger, f"/policy_node/{service}", Trigger.Request(),
                          [Trigger.Request() for _ in range(CALLERS)])
        unanswered = [i for i, r in enumerate(responses) if r is None]
        assert not unanswered, f"{len(unanswered)} of {CALLERS} requests never answered"
        assert all(r.success for r in responses), [r.message for r in responses]
