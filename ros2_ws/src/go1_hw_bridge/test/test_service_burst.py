"""hw_bridge_node as a process: every service request of a burst is answered (issue 25 item 6).

Issue 25: of 12 simultaneous /inject_fault requests 1-2 were never answered, nothing logged: a server's request
queue kept rclpy's default 10. The bridge's services (/estop first of all) are the operator's; 50 callers at once,
each a client of its own as 50 `ros2 service call`s would be, are all answered.
"""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
from impaired_loco_ros.qos import SERVICE_QOS
from std_srvs.srv import Trigger

from hw_bridge_rig import bridge_rig

pytestmark = [pytest.mark.integration, pytest.mark.slow]
CALLERS = 50
ANSWER_TIMEOUT = 30.0  # s for the whole burst; answered in well under 5 on a loaded 2-core machine


def call_once(client, timeout: float = 5.0, attempts: int = 5) -> Trigger.Response:
    """One warm-up call, sent again without an answer: FastDDS drops the response to a client whose response
    reader the server has not matched yet (a discovery race of brand-new clients, not what this test is about)."""
    for _ in range(attempts):
        future = client.call_async(Trigger.Request())
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if done.wait(timeout):
            return future.result()
        client.remove_pending_request(future)
    raise AssertionError(f"no answer to the warm-up call in {attempts} attempts")


@pytest.fixture
def bridge_probe(udp_ports):
    with bridge_rig(udp_ports) as rig:
        rig.launch()
        yield rig.probe


@pytest.mark.parametrize("service", ["/estop", "/hw_bridge/damp", "/hw_bridge/stand_up"])
def test_a_burst_of_requests_to_the_bridge_is_all_answered(bridge_probe, service):
    probe = bridge_probe
    node = rclpy.create_node("callers", context=probe.context)
    probe.executor.add_node(node)
    # The clients keep SERVICE_QOS's depth too (test_service_burst of the bringup: with the default 10, answers
    # the server sent never reached their caller): the burst meets the server's queue alone.
    clients = [node.create_client(Trigger, service, qos_profile=SERVICE_QOS) for _ in range(CALLERS)]
    for client in clients:
        assert client.wait_for_service(timeout_sec=20.0), f"{service} not available"
        call_once(client)
    done = threading.Semaphore(0)
    start = time.monotonic()
    futures = [client.call_async(Trigger.Request()) for client in clients]
    for future in futures:
        future.add_done_callback(lambda _f: done.release())
    for _ in futures:
        if not done.acquire(timeout=ANSWER_TIMEOUT):
            break
    answered = [f.result() for f in futures if f.done()]
    print(f"{service}: {len(answered)} of {CALLERS} answered in {time.monotonic() - start:.2f} s")
    assert len(answered) == CALLERS, f"{CALLERS - len(answered)} of {CALLERS} requests to {service} never answered"
    if service != "/hw_bridge/stand_up":  # refused in damping without a fresh state, or going: answered either way
        assert all(r.success for r in answered), [r.message for r in answered if not r.success]
    if service == "/estop":  # and executed: each warm-up call and each of the burst counted once
        probe.wait_bridge_status(lambda _l, _m, v: int(v.get("estops", 0)) == 2 * CALLERS, timeout=10.0)
