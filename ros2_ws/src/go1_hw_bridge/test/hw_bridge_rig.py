"""Test rig for the node-level tests: a scriptable fake Go1 on UDP, a probe ROS node, process launchers.

The fake Go1 is the robot side written with this package's codec (go1_protocol); the bridge under test talks
to it through the official SDK. It records every LowCmd with its arrival time, so tests can see exactly what
the bridge sent and when.

These tests run beside training jobs on two cores: they wait for what they expect (with deadlines of seconds)
instead of sleeping a fixed time and reading once, and the rig measures what the bridge did, not when the test
process got round to looking (kernel receive timestamps, diagnostics scanned in order, deep counting queues).
"""

from __future__ import annotations

import bisect
import os
import random
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import Counter, defaultdict, deque
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from impaired_loco_ros.qos import RELIABLE_QOS
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from impaired_loco import robot_spec as spec

from go1_hw_bridge import go1_protocol as p
from go1_hw_bridge.errors import ProtocolError

N = spec.NUM_JOINTS
HERE = Path(__file__).resolve().parent
# Linux's SO_TIMESTAMPNS (asm-generic value, x86_64 and arm64; Python's socket module does not export it): each
# datagram carries the CLOCK_REALTIME time the kernel queued it.
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_TIMESPEC = struct.Struct("@qq")
# The fake Go1 shares this process's GIL with the probe's executor thread. At the default switch interval (5 ms)
# it waits up to 5 ms for the GIL after each datagram, misses the bridge's 2 ms cycles and answers in bursts
# (measured under load: a third of the bridge's cycles found no state). The bridge sets 0.1 ms for the same reason.
FAKE_SWITCH_INTERVAL = 0.0001  # s
# After an injected packet the fake leaves this many LowCmds unanswered (see FakeGo1._let_the_bridge_read_it).
INJECT_HOLD = 2


def ros_env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return env


def random_domain() -> int:
    return random.randint(1, 200)


class FakeGo1(threading.Thread):
    """Answers each LowCmd with a LowState of `q`, `dq`, `tau_est`, `quaternion`; `replying` False drops them;
    packets put in `inject` are sent instead of the next replies, each one alone (nothing else reaches the bridge
    before it has read it: see `_let_the_bridge_read_it`). An entry may be a function of the current state packet,
    called when it is sent: a packet meant to be current must carry the tick of then, not of when it was queued
    (the fake goes on answering meanwhile, and an older tick is rightly stale to the bridge).

    `commands` holds (arrival time, command): the time the kernel queued the datagram, on time.monotonic()'s clock,
    not the time this thread read it (on a loaded machine it can be tens of milliseconds behind)."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.settimeout(0.05)
        self.q = spec.DEFAULT_JOINT_POS.copy()
        self.dq = np.zeros(N)
        self.tau_est = np.zeros(N)
        self.quaternion = np.array([1.0, 0.0, 0.0, 0.0])
        self.replying = True
        self.inject: deque[bytes | Callable[[bytes], bytes]] = deque()
        self.commands: deque[tuple[float, p.MotorCommands]] = deque(maxlen=50_000)
        self.counters: Counter[str] = Counter()
        self.tick = 0
        self._hold = 0
        self._switch_interval: float | None = None
        self._halt = threading.Event()

    def start(self) -> None:
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(FAKE_SWITCH_INTERVAL)  # restored by close()
        super().start()

    def state_packet(self) -> bytes:
        pad = np.zeros(20 - N)
        return p.encode_low_state(p.LowStateFields(
            motor_mode=np.full(20, p.MODE_SERVO, dtype=np.uint8), q=np.concatenate([self.q, pad]),
            dq=np.concatenate([self.dq, pad]), ddq=np.zeros(20), tau_est=np.concatenate([self.tau_est, pad]),
            temperature=np.full(20, 35, dtype=np.int8), quaternion=self.quaternion, gyroscope=np.zeros(3),
            accelerometer=np.array([0.0, 0.0, 9.81]), rpy=np.zeros(3), foot_force=np.full(4, 31.0),
            foot_force_est=np.full(4, 31.0), tick=self.tick,
        ))

    def _read(self) -> tuple[bytes, tuple, float]:
        """One datagram, its sender and its arrival time (monotonic clock); raises socket.timeout/OSError."""
        packet, ancillary, _, peer = self.sock.recvmsg(4096, socket.CMSG_SPACE(_TIMESPEC.size))
        now, now_ns = time.monotonic(), time.time_ns()
        arrival = now
        for level, kind, data in ancillary:
            if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
                sec, nsec = _TIMESPEC.unpack_from(data)
                arrival = now - max(now_ns - (sec * 1_000_000_000 + nsec), 0) * 1e-9
        return packet, peer, arrival

    def _record(self, packet: bytes, arrival: float) -> bool:
        try:
            self.commands.append((arrival, p.decode_low_cmd(packet)))
        except ProtocolError as err:
            self.counters[err.counter] += 1
            return False
        self.tick += 2
        return True

    def run(self) -> None:
        while not self._halt.is_set():
            try:
                packet, peer, arrival = self._read()
            except (socket.timeout, OSError):
                continue
            if not self._record(packet, arrival) or not self.replying:
                continue
            if self._hold:
                self._hold -= 1
            elif self.inject:
                packet = self.inject.popleft()
                self.sock.sendto(packet(self.state_packet()) if callable(packet) else packet, peer)
                self._let_the_bridge_read_it()
            else:
                self.sock.sendto(self.state_packet(), peer)

    def _let_the_bridge_read_it(self) -> None:
        """Keep every other reply back until the bridge has read the packet just sent.

        The SDK's Recv() consumes every datagram queued and reports only the newest: a reply that follows an
        injected packet before the bridge's next read hides it from the bridge's counters (under load this fake
        answers in bursts, and bad_crc came out 5 instead of 6). The bridge reads at the start of each cycle and
        sends after, so the second LowCmd it sends after this packet comes from a cycle that read it. LowCmds
        queued here now were sent before it: drain them (recorded, unanswered), then leave the next INJECT_HOLD
        unanswered (one more than needed, for loopback delivery). Exact without /joint_commands: an express cycle
        sends without reading.
        """
        self.sock.settimeout(0.0)
        try:
            while True:
                packet, _, arrival = self._read()
                self._record(packet, arrival)
        except OSError:  # BlockingIOError: drained
            pass
        finally:
            self.sock.settimeout(0.05)
        self._hold = INJECT_HOLD

    def wait_for_commands(self, timeout: float = 20.0) -> None:
        start = time.monotonic()
        while not self.commands:
            if time.monotonic() - start > timeout:
                raise TimeoutError("the bridge sent no LowCmd")
            time.sleep(0.05)

    def since(self, t0: float) -> list[tuple[float, p.MotorCommands]]:
        """The LowCmds read so far that arrived at or after `t0`."""
        commands = list(self.commands)
        return commands[bisect.bisect_left(commands, t0, key=lambda tc: tc[0]):]

    def wait_until(self, t: float, timeout: float = 10.0) -> None:
        """Until this fake has read the LowCmds that arrived up to `t` (one that arrived at or after it)."""
        deadline = time.monotonic() + timeout
        while not self.commands or self.commands[-1][0] < t:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no LowCmd read that arrived after t={t:.3f} within {timeout} s")
            time.sleep(0.01)

    def first_since(self, t0: float, predicate: Callable[[p.MotorCommands], bool],
                    timeout: float = 10.0) -> float:
        """Arrival time of the first LowCmd at or after `t0` for which `predicate` holds, waiting for it."""
        deadline = time.monotonic() + timeout
        while True:
            hit = next((t for t, c in self.since(t0) if predicate(c)), None)
            if hit is not None:
                return hit
            if time.monotonic() > deadline:
                raise TimeoutError(f"no such LowCmd within {timeout} s ({len(self.since(t0))} read since t0)")
            time.sleep(0.01)

    def close(self) -> None:
        self._halt.set()
        self.join(10.0)  # the thread stops (within its 50 ms socket timeout) before its socket closes
        self.sock.close()
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)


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
        future = client.call_async(Trigger.Request())
        start = time.monotonic()
        while not future.done():
            if time.monotonic() - start > timeout:
                raise TimeoutError(f"service {service} did not answer")
            time.sleep(0.01)
        return future.result()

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
    refused it for want of a fresh robot state (the in-process fake Go1 stalled at that moment).
    """
    for attempt in range(1, attempts + 1):
        response = probe.call("/hw_bridge/stand_up")
        if not response.success and "no fresh robot state" in response.message and attempt < attempts:
            time.sleep(0.5)
            continue
        assert response.success, response.message
        try:
            probe.wait_bridge_status(lambda _level, _message, values: values["mode"] == "hold", timeout)
            return
        except TimeoutError as error:
            if attempt == attempts:
                raise TimeoutError(f"stand-up did not reach hold in {attempts} attempt(s): {error}") from None
            probe.wait_bridge_status(lambda _level, _message, values: values["mode"] == "damping", timeout)


# The robot-state watchdog's 50 ms is tested in test_supervisor.py and by the robot going quiet; processes that
# share two cores with a training run can stall that long, which is not what these tests are about.
LOADED_MACHINE_STATE_TIMEOUT = "supervisor.state_timeout:=0.25"


def retry_after_rig_stall(probe: Probe, attempt: Callable[[], dict[str, str] | None], attempts: int = 3) -> None:
    """Run `attempt` until it returns None (it got what the test is about).

    The fake Go1 is a thread of the test process: on a loaded machine it can miss the bridge's 50 ms state
    watchdog, and the bridge damps, by design. That is the rig's stall, not the subject of a test, so an attempt
    that returns the bridge's status values (it found the bridge damping too early) is made again, as an operator
    would stand up and enable again, but only when the bridge's `state_timeouts` grew meanwhile; damping for any
    other reason fails with the bridge's values.
    """
    for k in range(1, attempts + 1):
        timeouts = int(probe.bridge_status()[2].get("state_timeouts", 0))
        values = attempt()
        if values is None:
            return
        assert int(values.get("state_timeouts", 0)) > timeouts, f"damped, not for a rig stall: {values}"
        assert k < attempts, f"the rig stalled in each of {attempts} attempts: {values}"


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
