"""The shared node lifecycle, as a process: stop signals, startup errors, exit codes."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time

import pytest

# A node whose factory fails, or that spins until a signal and then reports, from close(), whether the ROS
# context was still up (it must be: close() logs and publishes).
NODE_SCRIPT = textwrap.dedent('''
    import sys
    import rclpy
    from rclpy.node import Node
    from impaired_loco_ros.node_main import StartupError, run_node

    class Probe(Node):
        def __init__(self):
            super().__init__("probe")
            if sys.argv[1] == "fail":
                raise StartupError("no bundle at /nowhere: pass -p policy:=NAME")
            print("spinning", flush=True)

        def close(self):
            print(f"close: context ok={rclpy.ok()}", flush=True)
            self.get_logger().info("closing")

    sys.exit(run_node("probe", Probe))
''')


def start(mode: str) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(100, 200)), PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-c", NODE_SCRIPT, mode], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def test_a_startup_error_is_one_fatal_line_and_exit_code_1():
    proc = start("fail")
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, out
    assert "Traceback" not in out
    fatal = [line for line in out.splitlines() if "FATAL" in line]
    assert len(fatal) == 1 and "cannot start: no bundle at /nowhere: pass -p policy:=NAME" in fatal[0], out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_stop_signal_closes_the_node_with_the_context_still_up(sig):
    proc = start("spin")
    assert proc.stdout.readline().strip() == "spinning"
    time.sleep(0.2)
    t0 = time.monotonic()
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert "close: context ok=True" in out and "closing" in out, out
    assert "Traceback" not in out
    assert time.monotonic() - t0 < 5.0

