"""teleop_keyboard's zero command on the way out, in a terminal: its warning says the truth.

A subscriber that took the zero means no warning, on every quit (before, a 1 s wait for the acknowledgement
warned 3 quits of 3: Fast DDS acknowledges on its next heartbeat, within 3 s); a subscriber that cannot take it
(stopped) gets the warning.
"""

from __future__ import annotations

import os
import pty
import random
import select
import signal
import subprocess
import sys
import time

from impaired_loco_ros.discovery import udp_instead_of_localhost
from impaired_loco_teleop.teleop_keyboard import STOP_ACK_TIMEOUT
from terminal import end_terminal, read_terminal

WARNING = "the zero command was not acknowledged"
# /cmd_vel remapped to a topic of this test alone: other tests on this machine may share its random domain.
TOPIC = f"/cmd_vel_{os.getpid()}"
# Prints vx of every command it gets, one line each, as a policy node would take them (reliable, volatile).
SUBSCRIBER = f"""
import rclpy
from geometry_msgs.msg import Twist
from rclpy.executors import ExternalShutdownException
from impaired_loco_ros.qos import RELIABLE_QOS
rclpy.init()
node = rclpy.create_node("cmd_vel_listener")
node.create_subscription(Twist, "{TOPIC}", lambda m: print(m.linear.x, flush=True), RELIABLE_QOS)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def private_env() -> dict[str, str]:
    """A random domain, discovery on this host only, over the project's UDP profile (as the stack's nodes)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(1, 100)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.update(udp_instead_of_localhost(env))
    return env


class Listener:
    def __init__(self, env: dict[str, str]) -> None:
        self.proc = subprocess.Popen([sys.executable, "-c", SUBSCRIBER], env=env, stdout=subprocess.PIPE,
                                     start_new_session=True)
        self.received: list[float] = []
        self._partial = b""

    def take(self, seconds: float) -> list[float]:
        """What it received so far, after reading its output for `seconds`."""
        fd = self.proc.stdout.fileno()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if select.select([fd], [], [], 0.05)[0]:
                *lines, self._partial = (self._partial + os.read(fd, 4096)).split(b"\n")
                self.received += [float(line) for line in lines]
        return self.received

    def close(self) -> None:
        os.killpg(self.proc.pid, signal.SIGCONT)
        os.killpg(self.proc.pid, signal.SIGINT)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def _quit_once(env: dict[str, str], listener: Listener, stop_listener: bool = False) -> tuple[str, float]:
    """teleop_keyboard on a pty: wait until the listener gets its commands, drive (w), quit (x); its output and
    the seconds from x to its exit."""
    pid, fd = pty.fork()
    if pid == 0:  # the child: teleop on the pty, on the test's private domain
        os.execve(sys.executable, [sys.executable, "-m", "impaired_loco_teleop.teleop_keyboard", "--ros-args", "-r",
                                   f"/cmd_vel:={TOPIC}"], env)
    try:
        before = len(listener.received)
        screen = b""
        end = time.monotonic() + 60.0
        while len(listener.take(0.1)) == before and time.monotonic() < end:  # matched: its 10 Hz arrive
            screen += read_terminal(fd, 0.05)
        assert len(listener.received) > before, "the listener got nothing from teleop_keyboard"
        os.write(fd, b"w")
        screen += read_terminal(fd, 0.5)
        if stop_listener:
            os.killpg(listener.proc.pid, signal.SIGSTOP)
        os.write(fd, b"x")
        quit_at = time.monotonic()
        screen += read_terminal(fd, STOP_ACK_TIMEOUT + 5.0)
        _, status = os.waitpid(pid, 0)
        took = time.monotonic() - quit_at
        assert os.waitstatus_to_exitcode(status) == 0, screen.decode(errors="replace")
        return screen.decode(errors="replace"), took
    finally:
        end_terminal(pid, fd)


def test_three_quits_warn_never_when_the_zero_arrived():
    env = private_env()
    listener = Listener(env)
    try:
        for attempt in range(3):
            screen, took = _quit_once(env, listener)
            assert WARNING not in screen, f"quit {attempt + 1}: {screen}"
            assert listener.take(1.0)[-1] == 0.0, f"quit {attempt + 1}: the zero did not arrive"
            assert took < STOP_ACK_TIMEOUT + 2.0
    finally:
        listener.close()


def test_a_subscriber_that_cannot_take_the_zero_gets_the_warning():
    env = private_env()
    listener = Listener(env)
    try:
        screen, took = _quit_once(env, listener, stop_listener=True)
        assert WARNING in screen, screen
        assert took >= STOP_ACK_TIMEOUT - 0.5
    finally:
        listener.close()
