"""Test rig for the node-level tests: a scriptable fake Go1 on UDP, a probe ROS node, process launchers.

The fake Go1 is the robot side written with this package's codec (go1_protocol); the bridge under test talks
to it through the official SDK. It records every LowCmd with its arrival time, so tests can see exactly what
the bridge sent and when.
"""

from __future__ import annotations

import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter, deque
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from std_srvs.srv import Trigger

from impaired_loco import robot_spec as spec

from go1_hw_bridge import go1_protocol as p
from go1_hw_bridge.errors import ProtocolError

N = spec.NUM_JOINTS
HERE = Path(__file__).resolve().parent


def ros_env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return env


def random_domain() -> int:
    return random.randint(1, 200)


class FakeGo1(threading.Thread):
    """Answers each LowCmd with a LowState of `q`, `dq`, `tau_est`, `quaternion`; `replying` False drops them;
    packets put in `inject` are sent instead of the next replies."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.q = spec.DEFAULT_JOINT_POS.copy()
        self.dq = np.zeros(N)
        self.tau_est = np.zeros(N)
        self.quaternion = np.array([1.0, 0.0, 0.0, 0.0])
        self.replying = True
        self.inject: deque[bytes] = deque()
        self.commands: deque[tuple[float, p.MotorCommands]] = deque(maxlen=50_000)
        self.counters: Counter[str] = Counter()
        self.tick = 0
        self._halt = threading.Event()

    def state_packet(self) -> bytes:
        pad = np.zeros(20 - N)
        return p.encode_low_state(p.LowStateFields(
            motor_mode=np.full(20, p.MODE_SERVO, dtype=np.uint8), q=np.concatenate([self.q, pad]),
            dq=np.concatenate([self.dq, pad]), ddq=np.zeros(20), tau_est=np.concatenate([self.tau_est, pad]),
            temperature=np.full(20, 35, dtype=np.int8), quaternion=self.quaternion, gyroscope=np.zeros(3),
            accelerometer=np.array([0.0, 0.0, 9.81]), rpy=np.zeros(3), foot_force=np.full(4, 31.0),
            foot_force_est=np.full(4, 31.0), tick=self.tick,
        ))

    def run(self) -> None:
        while not self._halt.is_set():
            try:
                packet, peer = self.sock.recvfrom(4096)
            except (socket.timeout, OSError):
                continue
            t = time.monotonic()
            try:
                self.commands.append((t, p.decode_low_cmd(packet)))
            except ProtocolError as err:
                self.counters[err.counter] += 1
                continue
            self.tick += 2
            if self.replying:
                self.sock.sendto(self.inject.popleft() if self.inject else self.state_packet(), peer)

    def wait_for_commands(self, timeout: float = 20.0) -> None:
        start = time.monotonic()
        while not self.commands:
            if time.monotonic() - start > timeout:
                raise TimeoutError("the bridge sent no LowCmd")
            time.sleep(0.05)

    def since(self, t0: float) -> list[tuple[float, p.MotorCommands]]:
        return [(t, c) for t, c in list(self.commands) if t >= t0]

    def close(self) -> None:
        self._halt.set()
        self.join(2.0)
        self.sock.close()


def is_damping(cmd: p.MotorCommands) -> bool:
    return bool(np.all(cmd.kp[:N] == 0.0) and np.all(cmd.kd[:N] == spec.DAMPING_KD) and np.all(cmd.tau[:N] == 0.0))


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
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 10)
        self.counts: Counter[str] = Counter()
        self.latest: dict[str, object] = {}
        self._clients: dict[str, object] = {}
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - the context shuts down under the spinning thread at the end
            pass

    def count(self, msg_type, topic: str) -> None:
        def store(msg) -> None:
            self.counts[topic] += 1
            self.latest[topic] = msg

        self.node.create_subscription(msg_type, topic, store, qos_profile_sensor_data)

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

    def bridge_status(self, timeout: float = 5.0) -> tuple[int, str, dict[str, str]]:
        """(level, message, values) of the next hw_bridge diagnostics to arrive (they come at 1 Hz)."""
        start, seen = time.monotonic(), len(self.diagnostics)
        while time.monotonic() - start < timeout:
            for array in self.diagnostics[seen:]:
                for status in array.status:
                    if status.name == "hw_bridge":
                        return status.level, status.message, {kv.key: kv.value for kv in status.values}
            seen = len(self.diagnostics)
            time.sleep(0.05)
        raise TimeoutError("no hw_bridge diagnostics")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(2.0)


# The robot-state watchdog's 50 ms is tested in test_supervisor.py and by the robot going quiet; processes that
# share two cores with a training run can stall that long, which is not what these tests are about.
LOADED_MACHINE_STATE_TIMEOUT = "supervisor.state_timeout:=0.25"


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
