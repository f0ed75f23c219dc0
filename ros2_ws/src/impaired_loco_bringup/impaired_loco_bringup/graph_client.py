"""A small ROS client for scripts: call services, publish, record topics, from plain (non-callback) code.

The project CLI, the demo, the integration tests and the benchmark talk to the running nodes through it.
It owns its rclpy context (so a test can use a private ROS_DOMAIN_ID without touching the process's
default context) and spins it on a background thread; every method can be called from the main thread.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import rclpy
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import QoSProfile
from std_srvs.srv import Trigger

from impaired_loco_ros.qos import RELIABLE_QOS, SENSOR_QOS, SERVICE_QOS
POLICY_NODE = "/policy_node"


SPIN_WAKE = 0.05  # s the spin thread waits for work before it checks whether close() asked it to stop


class GraphError(RuntimeError):
    """A service is not there or did not answer in time; the message names it."""


@dataclass
class Recording:
    """Messages of one topic with their receipt times (time.perf_counter), appended by the spin thread."""

    messages: list[tuple[float, Any]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def snapshot(self) -> list[tuple[float, Any]]:
        with self.lock:
            return list(self.messages)

    def latest(self) -> Any | None:
        with self.lock:
            return self.messages[-1][1] if self.messages else None

    def clear(self) -> None:
        with self.lock:
            self.messages.clear()


def call_with_retries(client: Any, request: Any, timeout: float, attempts: int) -> Any | None:
    """Send `request` on an rclpy service client (whose node an executor spins) and wait `timeout` s for the
    answer, sending it again after each silence, at most `attempts` times; None when no answer came. Only for a
    request that may be repeated (see GraphClient.call)."""
    for _ in range(attempts):
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if done.wait(timeout):
            return future.result()
        client.remove_pending_request(future)
    return None


class GraphClient:
    def __init__(self, name: str = "il_client", domain_id: int | None = None) -> None:
        self.context = Context()
        domain = domain_id if domain_id is not None else int(os.environ.get("ROS_DOMAIN_ID", "0"))
        # No signal handlers: the caller owns Ctrl-C (it must stop its child processes in order).
        rclpy.init(context=self.context, domain_id=domain, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = Node(name, context=self.context)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=f"{name}_spin", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        # spin_once until close() asks, not spin(): the thread must be gone before anything it uses is destroyed.
        try:
            while not self._stop.is_set():
                self._executor.spin_once(timeout_sec=SPIN_WAKE)
        except ExternalShutdownException:
            pass

    def close(self) -> None:
        # Stop and join the spin thread before destroying what it spins: destroying the node first let the
        # thread trip over a dead handle and print a traceback at exit, and so did the executor's shutdown, which
        # destroys its guard conditions without waiting for a thread inside spin() ("InvalidHandle: ...
        # destruction was requested", at the end of the demo timeline); shutting the context down under it made
        # its next wait fail ("the given context is not valid").
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> "GraphClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def other_nodes(self, settle: float = 1.0) -> list[str]:
        """Nodes of other processes visible on this domain after `settle` s of discovery."""
        time.sleep(settle)
        own = self.node.get_name()
        graph = self.node.get_node_names_and_namespaces()
        return sorted(f"{ns.rstrip('/')}/{name}" for name, ns in graph if name != own)

    def wait_for_nodes(self, names: list[str], timeout: float) -> list[str]:
        """Wait until nodes with these names are discovered; returns the ones still missing."""
        def missing() -> list[str]:
            present = {name for name, _ in self.node.get_node_names_and_namespaces()}
            return [n for n in names if n not in present]

        wait_until(lambda: not missing(), timeout)
        return missing()

    @classmethod
    def on_free_domain(cls, name: str, attempts: int = 5) -> "GraphClient":
        """A client on a random ROS_DOMAIN_ID that no other process on this host uses right now.

        Concurrent test runs and demos on one machine each pick a random domain; with only ~100 usable ids
        two of them can meet, and then one run's nodes answer the other's. Checking the graph first makes
        that unlikely (it does not make it impossible: the other run may start right after the check).
        """
        from impaired_loco_bringup.processes import free_domain_id

        for _ in range(attempts):
            client = cls(name, domain_id=free_domain_id())
            if not client.other_nodes():
                return client
            client.close()
        raise GraphError(f"no free ROS_DOMAIN_ID found in {attempts} tries; too many ROS graphs on this machine")

    @property
    def domain_id(self) -> int:
        return self.context.get_domain_id()

    # --- topics -------------------------------------------------------------------------------------------
    def record(self, msg_type: type, topic: str, qos: QoSProfile = SENSOR_QOS) -> Recording:
        rec = Recording()

        def store(msg: Any) -> None:
            stamp = time.perf_counter()
            with rec.lock:
                rec.messages.append((stamp, msg))

        self.node.create_subscription(msg_type, topic, store, qos)
        return rec

    def publisher(self, msg_type: type, topic: str, qos: QoSProfile = RELIABLE_QOS):
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_for_subscribers(self, publisher, count: int = 1, timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while publisher.get_subscription_count() < count:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.05)
        return True

    # --- services -----------------------------------------------------------------------------------------
    def call(self, srv_type: type, name: str, request: Any, timeout: float = 10.0, attempts: int = 1) -> Any:
        """Call a service and wait for the answer; with `attempts` > 1, send the request again after each
        `timeout` without one. Only for a request that may be repeated: on a busy machine a server can answer
        before it has matched this client's response reader, and the response is then lost (FastDDS).

        Raises:
            GraphError: when the service does not appear or answer within `timeout` s (each attempt).
        """
        # A deep response queue: with rclpy's default 10, answers to a burst of callers were lost (SERVICE_QOS).
        client = self.node.create_client(srv_type, name, qos_profile=SERVICE_QOS)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise GraphError(f"service {name} is not available (is the node running, in this ROS_DOMAIN_ID?)")
            answer = call_with_retries(client, request, timeout, attempts)
            if answer is not None:
                return answer
            raise GraphError(f"service {name} did not answer within {timeout:.0f} s"
                             + (f" ({attempts} attempts)" if attempts > 1 else ""))
        finally:
            self.node.destroy_client(client)

    def trigger(self, name: str, timeout: float = 10.0) -> tuple[bool, str]:
        response = self.call(Trigger, name, Trigger.Request(), timeout)
        return response.success, response.message

    def policy_state(self, request: str, timeout: float = 10.0) -> tuple[bool, str]:
        """~/passive, ~/stand, ~/walk or ~/damp of the policy node."""
        return self.trigger(f"{POLICY_NODE}/{request}", timeout)

    def set_parameters(self, node: str, values: dict[str, Any], timeout: float = 10.0) -> list[Any]:
        """Set parameters of `node` (e.g. "/policy_node"): one request, which rclpy applies one parameter at a
        time as `ros2 param set` would; one rcl_interfaces/SetParametersResult per value, in order.

        Raises:
            GraphError: when the node's parameter service does not appear or answer within `timeout` s.
        """
        messages = [Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]
        request = SetParameters.Request(parameters=messages)
        # May be sent again (see call()): setting the same values twice has the effect of once.
        return list(self.call(SetParameters, f"{node}/set_parameters", request, timeout, attempts=3).results)

    def get_parameters(self, node: str, names: list[str], timeout: float = 10.0) -> dict[str, Any]:
        """The current values of `names` on `node`, as Python values."""
        response = self.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=names), timeout,
                             attempts=3)
        return {name: parameter_value_to_python(v) for name, v in zip(names, response.values)}


def wait_until(predicate: Callable[[], bool], timeout: float, period: float = 0.05) -> bool:
    """Poll `predicate` until it is true (True) or `timeout` s pass (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return predicate()


def diagnostic_values(array: Any, name_prefix: str) -> dict[str, str] | None:
    """key -> value of the first status in a DiagnosticArray whose name starts with `name_prefix`."""
    return status_values(_status(array, name_prefix))


def status_values(status: Any | None) -> dict[str, str] | None:
    """key -> value of a DiagnosticStatus, or None for None."""
    return None if status is None else {kv.key: kv.value for kv in status.values}


def _status(array: Any, name_prefix: str) -> Any | None:
    return next((status for status in array.status if status.name.startswith(name_prefix)), None)


def latest_diagnostics(recording: Recording, name_prefix: str) -> dict[str, str] | None:
    """The newest values one node published on a recorded /diagnostics, which every node shares."""
    return status_values(latest_status(recording, name_prefix))


def latest_status(recording: Recording, name_prefix: str) -> Any | None:
    """The newest DiagnosticStatus (level, message, values) one node published on a recorded /diagnostics."""
    for _, array in reversed(recording.snapshot()):
        status = _status(array, name_prefix)
        if status is not None:
            return status
    return None


RESTAND_SETTLE = 2.5  # s: two of the policy node's diagnostics
# How the policy node's damping message names a state gap past state_damp_timeout (controller._ladder).
STALE_INPUT = "stale input"


def damped_on_stale_input(recording: Recording) -> str | None:
    """The policy node's damping message when its latest diagnostics say it damped on a stale input, else None."""
    status = latest_status(recording, "policy_node")
    if status is None or STALE_INPUT not in status.message:
        return None
    return status.message if status_values(status).get("state") == "damping" else None


def wait_for_walk(
    diagnostics: Recording,
    timeout: float,
    failure: Callable[[], str | None] = lambda: None,
    on_state: Callable[[str], None] | None = None,
    client: GraphClient | None = None,
    restands: int = 0,
) -> None:
    """Until the policy node reports `walk` on a recorded /diagnostics.

    Args:
        failure: says why waiting is pointless (e.g. a node exited), or None.
        on_state: called with each new state on the way (passive, stand_up, and "restand: <why>").
        client, restands: stand up again through `client` (~/stand, then ~/walk once it stands), as an operator
            would, at most `restands` times, when the node damped on a stale input before walking: a state gap
            past state_damp_timeout, which a loaded machine can cause; any other damping fails at once.
    Raises:
        GraphError: when `failure()` gives a reason, the node damps before walking, or after `timeout` s.
    """
    deadline = time.monotonic() + timeout
    # After ~/stand the diagnostics say damping until the node's next status (1 Hz): "asked" skips those until
    # one says stand_up, or for RESTAND_SETTLE s (the ramp can damp again before a status shows it); then
    # "standing" asks ~/walk (refused until the ramp is done), and a damping counts again.
    shown, restand, asked_at = None, "", 0.0
    while True:
        if reason := failure():
            raise GraphError(reason)
        values = latest_diagnostics(diagnostics, "policy_node") or {}
        state = values.get("state")
        if state == "walk":
            return
        if state == "stand_up" and restand:
            restand = "standing"
            if client.policy_state("walk")[0]:
                restand = ""
        elif state == "damping" and (restand != "asked" or time.monotonic() - asked_at > RESTAND_SETTLE):
            stale = damped_on_stale_input(diagnostics)
            if stale is None or client is None or restands <= 0:
                raise GraphError(f"the policy node went to damping before walking (its diagnostics: {values})")
            restands -= 1
            if on_state is not None:
                on_state(f"restand: {stale}; standing up again, as an operator would")
            ok, message = client.policy_state("stand")
            if not ok:
                raise GraphError(f"the policy node damped on a stale input and refused ~/stand: {message}")
            restand, asked_at = "asked", time.monotonic()
        if state is not None and state != shown and on_state is not None:
            on_state(state)
            shown = state
        if time.monotonic() > deadline:
            raise GraphError(f"the policy node is not walking after {timeout:.0f} s (state {state})")
        time.sleep(0.1)
