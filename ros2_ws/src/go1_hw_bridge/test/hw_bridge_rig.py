"""Test rig for the node-level tests: the fake Go1 (fake_go1.py), a probe ROS node, process launchers.

These tests run beside training jobs on two cores: they wait for what they expect (with deadlines of seconds)
instead of sleeping a fixed time and reading once, and the rig measures what the bridge did, not when the test
process got round to looking (kernel receive timestamps, diagnostics scanned in order, deep counting queues).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter, defaultdict, deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from fake_go1 import FakeGo1
from impaired_loco_bringup.graph_client import call_with_retries
from impaired_loco_bringup.processes import REALTIME_PRIORITY, isolated_env, realtime_available
from impaired_loco_bringup.processes import free_domain_id as random_domain  # the tests' name for it
from impaired_loco_ros.qos import RELIABLE_QOS
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from impaired_loco import robot_spec as spec

from go1_hw_bridge import go1_protocol as p
from go1_hw_bridge.supervisor import SupervisorConfig

__all__ = ["FakeGo1"]  # the tests take the fake from here with the rest of the rig

N = spec.NUM_JOINTS
HERE = Path(__file__).resolve().parent
# The robot side of the rig (the fake Go1, the emulator) and the processes the robot runs SCHED_FIFO, where this
# user may (docs/real_go1.md): at normal priority next to CPU burners they stall past the bridge's watchdogs.
RT = REALTIME_PRIORITY if realtime_available() else 0


def ros_env(domain: int) -> dict[str, str]:
    """The stack's private-graph environment (`isolated_env`), with the children's output unbuffered for the log."""
    return {**isolated_env(domain), "PYTHONUNBUFFERED": "1"}


def is_damping(cmd: p.MotorCommands) -> bool:
    return bool(np.all(cmd.kp[:N] == 0.0) and np.all(cmd.kd[:N] == spec.DAMPING_KD) and np.all(cmd.tau[:N] == 0.0))


# The probe's counting subscriptions: best effort like the publishers (docs/INTERFACES.md), but a deep reader
# queue, so that what they count is what the bridge published, not what this process, stalled for a few tens of
# milliseconds by the training run, managed to take before the sensor-data queue (5) overflowed.
COUNT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)


def stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class Probe:
    """A ROS node in the test process, in its own context and domain, spun on a thread."""

    def __init__(self, domain: int) -> None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("hw_bridge_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.diagnostics: list[DiagnosticArray] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, RELIABLE_QOS)
        self.counts: Counter[str] = Counter()
        self.latest: dict[str, object] = {}
        self.stamps: defaultdict[str, deque[float]] = defaultdict(lambda: deque(maxlen=100_000))
        self._clients: dict[str, object] = {}
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - the context shuts down under the spinning thread at the end
            pass

    def count(self, msg_type, topic: str) -> None:
        """Count `topic`'s messages, keep the latest and (stamped messages) the header stamps (s)."""
        def store(msg) -> None:
            self.counts[topic] += 1
            self.latest[topic] = msg
            if hasattr(msg, "header"):
                self.stamps[topic].append(stamp_s(msg.header.stamp))

        self.node.create_subscription(msg_type, topic, store, COUNT_QOS)

    def stamped_between(self, topic: str, start: float, end: float) -> int:
        """Messages of `topic` received so far whose header stamp is in (start, end]."""
        return sum(1 for t in list(self.stamps[topic]) if start < t <= end)

    def wait_for_stamp(self, topic: str, t: float, timeout: float = 10.0) -> None:
        """Until a message of `topic` stamped after `t` has been received (the ones before it are in, but for
        reordering, which a best-effort topic on one host does not do)."""
        deadline = time.monotonic() + timeout
        while not self.stamps[topic] or self.stamps[topic][-1] <= t:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {topic} stamped after {t:.3f} within {timeout} s")
            time.sleep(0.02)

    def call(self, service: str, timeout: float = 30.0) -> Trigger.Response:
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(Trigger, service)
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f"service {service} not available")
            # The server sees the request before its response writer has matched a brand-new client's reader
            # (FastDDS): the first response would be lost. Give discovery a moment.
            time.sleep(0.5)
        answer = call_with_retries(client, Trigger.Request(), timeout, attempts=1)
        if answer is None:
            raise TimeoutError(f"service {service} did not answer")
        return answer

    def diagnostics_seen(self) -> int:
        """A mark for `wait_bridge_status(after=...)`: the diagnostics received so far."""
        return len(self.diagnostics)

    def bridge_statuses(self, after: int, upto: int | None = None) -> list[tuple[float, int, str, dict[str, str]]]:
        """(stamp, level, message, values) of each hw_bridge status received after mark `after` (up to mark
        `upto`), in order."""
        out = []
        for array in self.diagnostics[after:upto]:
            for status in array.status:
                if status.name == "hw_bridge":
                    out.append((stamp_s(array.header.stamp), status.level, status.message,
                                {kv.key: kv.value for kv in status.values}))
        return out

    def wait_bridge_status(
        self, predicate: Callable[[int, str, dict[str, str]], bool], timeout: float = 10.0, after: int | None = None,
    ) -> tuple[int, str, dict[str, str]]:
        """(level, message, values) of the first hw_bridge status after mark `after` (default: now) for which
        `predicate(level, message, values)` holds. Every status is looked at, in order (they come at 1 Hz), so
        the one returned is the first that shows the condition."""
        seen = self.diagnostics_seen() if after is None else after
        deadline, last = time.monotonic() + timeout, None
        while True:
            mark = self.diagnostics_seen()
            for _, level, message, values in self.bridge_statuses(seen, mark):
                last = (level, message, values)
                if predicate(level, message, values):
                    return last
            seen = mark
            if time.monotonic() > deadline:
                raise TimeoutError(f"no hw_bridge status as expected within {timeout} s; last: {last}")
            time.sleep(0.05)

    def bridge_status(self, timeout: float = 5.0) -> tuple[int, str, dict[str, str]]:
        """(level, message, values) of the next hw_bridge diagnostics to arrive (they come at 1 Hz)."""
        try:
            return self.wait_bridge_status(lambda *_: True, timeout)
        except TimeoutError:
            raise TimeoutError("no hw_bridge diagnostics") from None

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(2.0)


def stand_up(probe: Probe, timeout: float = 10.0, attempts: int = 1) -> None:
    """~/stand_up, then wait (bounded) for the bridge to report HOLD.

    With `attempts` > 1 the request is repeated, as an operator would, when the bridge damped during the ramp
    instead (a state gap over its watchdog on a loaded machine ends the stand-up in DAMPING, by design), or
    refused it for want of a fresh robot state (the bridge, at normal scheduling in most of these tests, stalled
    at that moment).
    """
    for attempt in range(1, attempts + 1):
        response = probe.call("/hw_bridge/stand_up")
        if not response.success and "no fresh robot state" in response.message and attempt < attempts:
            print(f"rig stall: stand_up refused ({response.message}); again")
            time.sleep(0.5)
            continue
        assert response.success, response.message
        try:
            probe.wait_bridge_status(lambda _level, _message, values: values["mode"] == "hold", timeout)
            return
        except TimeoutError as error:
            if attempt == attempts:
                raise TimeoutError(f"stand-up did not reach hold in {attempts} attempt(s): {error}") from None
            print(f"rig stall: stand-up did not reach hold ({error}); again")
            probe.wait_bridge_status(lambda _level, _message, values: values["mode"] == "damping", timeout)


def descends_the_stop_ladder(fake: FakeGo1, t_kill: float, held_kp: float) -> tuple[float, float]:
    """The LowCmds after the command source died at `t_kill`: its last command held (kp `held_kp`), then the
    crouch and the lie-down (stand gains), then damping, in that order and within the ladder's times
    (impaired_loco.stop_ladder); returns (the first crouch LowCmd's time, the first damping one's) after t_kill.
    Times are the LowCmds' arrival at the fake's socket (kernel timestamps): a test process that the loaded machine
    stalls reads them late but measures them right."""
    config = SupervisorConfig()
    t_damp = fake.first_since(t_kill, is_damping, timeout=10.0)
    fake.wait_until(t_damp + 0.5)  # half a second of what came after
    after = fake.since(t_kill)
    assert held_kp != spec.STAND_KP, "the crouch is told from the held command by its stand gains"
    t_crouch = next(t for t, c in after if c.kp[0] != held_kp)
    print(f"after the kill: crouching at {1e3 * (t_crouch - t_kill):.1f} ms, "
          f"damping at {1e3 * (t_damp - t_kill):.1f} ms")
    # The watchdog counts from the last message received, which left the publisher before the kill, and each rung
    # ends on a cycle; allowance: the loop's wake-up lateness on this loaded machine.
    assert t_crouch - t_kill <= config.command_timeout + config.hold_timeout + 0.005
    assert t_damp - t_kill <= config.command_timeout + SupervisorConfig().lie_down_duration + config.hold_timeout \
        + config.stop_duration + config.settle_duration + 0.01
    assert all(c.kp[0] == held_kp and not is_damping(c) for t, c in after if t < t_crouch)  # followed, then held
    assert all(c.kp[0] == spec.STAND_KP for t, c in after if t_crouch <= t < t_damp)  # crouch, lie down
    assert all(is_damping(c) for t, c in after if t >= t_damp)  # never back to the held command
    return t_crouch, t_damp


# The robot-state watchdog's 50 ms is tested in test_supervisor.py and at the node by the robot going quiet
# (test_hw_bridge_node: test_the_state_watchdog_damps_at_the_robots_50_ms); the other bridge tests run at 0.25 s.
# On this machine kind every thread of a process stops now and then, SCHED_FIFO ones too: a thread's 1 ms wake-ups
# came 109-111 ms late 6 times in 180 s at SCHED_FIFO beside the load of other sessions (134 ms at normal priority;
# benchmarks/stall.json), issue 25 saw a 104 ms stall in `make test`. A bridge stalled that long reads no state
# for as long, and at 50 ms a test of 20 s would damp about every other run, which is not what the tests are about;
# 0.25 s is more than twice the longest stall measured.
LOADED_MACHINE_STATE_TIMEOUT = "supervisor.state_timeout:=0.25"


def retry_after_rig_stall(probe: Probe, attempt: Callable[[], dict[str, str] | None], attempts: int = 3,
                          counters: tuple[str, ...] = ("state_timeouts",)) -> None:
    """Run `attempt` until it returns None (it got what the test is about).

    The bridge runs at normal scheduling in most of these tests (the default configuration): on a loaded machine
    its loop can stall past its own state watchdog, and it damps, by design. That is the loaded machine, not the
    subject of a test (the fake Go1 answers from a process of its own at SCHED_FIFO), so an attempt
    that returns the bridge's status values (it found the bridge damping too early) is made again, as an operator
    would stand up and enable again, but only when one of the bridge's `counters` grew meanwhile; damping for any
    other reason fails with the bridge's values. A test whose publisher is a process of its own at normal
    scheduling adds `command_timeouts`: that process stalls on a loaded machine too.
    """
    for k in range(1, attempts + 1):
        before = probe.bridge_status()[2]
        values = attempt()
        if values is None:
            return
        grew = [c for c in counters if int(values.get(c, 0)) > int(before.get(c, 0))]
        assert grew, f"damped, not for a rig stall: {values}"
        assert k < attempts, f"the rig stalled in each of {attempts} attempts: {values}"
        print(f"rig stall: attempt {k} damped on {', '.join(grew)} ({values.get('last_event')}); again")


def start_bridge(robot_port: int, local_port: int, domain: int, *params: str) -> subprocess.Popen:
    args = [sys.executable, "-m", "go1_hw_bridge.hw_bridge_node", "--ros-args",
            "-p", "udp.robot_ip:=127.0.0.1", "-p", f"udp.robot_port:={robot_port}",
            "-p", f"udp.local_port:={local_port}", "-p", LOADED_MACHINE_STATE_TIMEOUT]
    for param in params:
        args += ["-p", param]
    return subprocess.Popen(args, env=ros_env(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def start_publisher(domain: int, *args: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, str(HERE / "command_publisher.py"), *args], env=ros_env(domain),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert proc.stdout.readline().strip() == "publishing"
    return proc


def stop(proc: subprocess.Popen, timeout: float = 10.0) -> str:
    """SIGINT (a clean shutdown), then SIGKILL if it hangs; returns the output."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.stdout.read() if proc.stdout else ""


class BridgeRig:
    """A fake Go1 on `robot_port`, a probe node in a fresh domain, and the processes `launch` and `publisher` start
    there; `close` stops them, the last started first."""

    def __init__(self, robot_port: int, local_port: int) -> None:
        self.robot_port, self.local_port = robot_port, local_port
        self.domain = random_domain()
        self.fake = FakeGo1(robot_port, RT)
        self.fake.start()
        self.probe = Probe(self.domain)
        self.procs: list[subprocess.Popen] = []

    def launch(self, *params: str) -> subprocess.Popen:
        """The bridge process with `params`, once the fake Go1 gets its LowCmds."""
        proc = start_bridge(self.robot_port, self.local_port, self.domain, *params)
        self.procs.append(proc)
        self.fake.wait_for_commands()
        return proc

    def publisher(self, *args: str) -> subprocess.Popen:
        proc = start_publisher(self.domain, *args)
        self.procs.append(proc)
        return proc

    def close(self) -> list[str]:
        """Stop the processes, the probe and the fake; returns the processes' outputs."""
        outputs = [stop(proc) for proc in reversed(self.procs)]
        self.probe.close()
        self.fake.close()
        return outputs


@contextmanager
def bridge_rig(udp_ports: tuple[int, int]) -> Iterator[BridgeRig]:
    """A `BridgeRig`, closed at the end; none of its processes may have printed a traceback."""
    rig = BridgeRig(*udp_ports)
    try:
        yield rig
    finally:
        outputs = rig.close()
    for out in outputs:
        assert "Traceback" not in out, out
