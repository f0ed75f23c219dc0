"""The Go1 remote end to end: go1_emulator plays a scripted remote in LowState.wirelessRemote -> hw_bridge_node
publishes /joy at the policy rate -> joy_teleop (go1_remote mapping) -> /cmd_vel behind the L1 deadman, and
L2+B -> the bridge's /estop (damping latched), as L2+B damps a Go1 on its own firmware."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from impaired_loco_ros.qos import RELIABLE_QOS, SENSOR_QOS
from sensor_msgs.msg import Joy

from go1_hw_bridge import remote
from hw_bridge_rig import random_domain, ros_env, start_bridge, stop
from impaired_loco_bringup.graph_client import GraphClient, wait_until

pytestmark = [pytest.mark.integration, pytest.mark.slow]
STICK_FROM, STICK_TO, CHORD_AT = 10.0, 25.0, 28.0  # s after the emulator starts


def test_remote_drives_joy_teleop_and_l2_b_latches_the_estop(udp_ports, tmp_path):
    robot_port, local_port = udp_ports
    script = tmp_path / "remote.yaml"
    script.write_text(yaml.safe_dump([
        {"t": 0.0},
        {"t": STICK_FROM, "buttons": ["L1"], "ly": 0.8},
        {"t": STICK_TO},
        {"t": CHORD_AT, "buttons": ["L2", "B"]},
    ]))
    domain = random_domain()
    emulator = subprocess.Popen(
        [sys.executable, "-m", "go1_hw_bridge.go1_emulator", "--port", str(robot_port), "--remote-script", str(script)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    started = time.monotonic()
    bridge = start_bridge(robot_port, local_port, domain)
    teleop = subprocess.Popen(
        [sys.executable, "-m", "impaired_loco_teleop.joy_teleop_node", "--ros-args", "-p", "mapping:=go1_remote"],
        env=ros_env(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client = GraphClient("remote_probe", domain_id=domain)
    try:
        joy = client.record(Joy, "/joy", SENSOR_QOS)
        cmd = client.record(Twist, "/cmd_vel", RELIABLE_QOS)
        diagnostics = client.record(DiagnosticArray, "/diagnostics", RELIABLE_QOS)
        assert wait_until(lambda: len(joy.snapshot()) > 50, 60.0), "no /joy from the bridge"
        stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in joy.snapshot()[-50:]]
        # Decimated from the 500 Hz states to the policy rate (stamps are taken at publishing, after the
        # decision on receipt times: half a period of slack for that, far from the 2 ms of every state).
        assert np.min(np.diff(stamps)) >= 0.5 * 0.02, "/joy faster than the policy rate"

        def stick_up() -> bool:
            m = joy.latest()
            return m is not None and m.buttons[remote.JOY_BUTTONS.index("L1")] == 1
        assert wait_until(stick_up, STICK_FROM + 60.0), "the scripted deadman never showed on /joy"
        m = joy.latest()
        assert m.axes[1] == pytest.approx(0.8, abs=1e-6)  # as read: joy_teleop's mapping applies the dead zone
        assert len(m.axes) == len(remote.JOY_AXES) and len(m.buttons) == len(remote.JOY_BUTTONS)
        assert wait_until(lambda: cmd.latest() is not None and cmd.latest().linear.x > 0.5, 10.0), "no /cmd_vel"

        def estop() -> bool:
            for _, array in reversed(diagnostics.snapshot()):
                for status in array.status:
                    if status.name == "hw_bridge":
                        return {kv.key: kv.value for kv in status.values}.get("estop") == "true"
            return False
        assert wait_until(estop, max(0.0, CHORD_AT - (time.monotonic() - started)) + 30.0), "L2+B did not e-stop"
        assert cmd.latest().linear.x == 0.0, "deadman released: zero command"
    finally:
        client.close()
        outputs = [stop(p) for p in (teleop, bridge)]
        emulator.terminate()
        emulator.wait(10)
    assert "chord: damp" in outputs[0] and "/estop: " in outputs[0], outputs[0]
