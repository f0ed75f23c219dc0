"""joy_teleop takes one /joy source and only plausible messages (issue 25): a rogue /joy beside the idle remote
drove 14 of 33 /cmd_vel at its 1.5 m/s; a corrupt frame of all 16 remote buttons fired damp, stand, walk and
estop_reset at once; lx = -3e38 gave full stick."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from hypothesis import given
from hypothesis import strategies as st
from impaired_loco_ros.qos import RELIABLE_QOS
from sensor_msgs.msg import Joy

from impaired_loco.joystick import MAX_BUTTONS
from impaired_loco.policy_bundle import POLICIES_DIR
from impaired_loco_bringup.graph_client import GraphClient, wait_until
from impaired_loco_teleop.joy_teleop import JoyTeleop, load_mapping
from impaired_loco_bringup.processes import isolated_env

RANGES = np.array([[-1.0, 1.5], [-0.3, 0.3], [-0.5, 0.5]])
REMOTE = load_mapping("go1_remote")
L1, LY = REMOTE.buttons["L1"], REMOTE.axes["vx"].axis


def remote_joy(*pressed: str, ly: float = 0.0) -> tuple[list[float], list[int]]:
    axes, buttons = [0.0] * 5, [0] * 16
    axes[LY] = ly
    for name in pressed:
        buttons[REMOTE.buttons[name]] = 1
    return axes, buttons


def test_a_frame_with_every_button_fires_nothing_and_drives_nothing():
    teleop = JoyTeleop(REMOTE, RANGES)
    axes, _ = remote_joy(ly=1.0)
    for k in range(10):
        out = teleop.update(axes, [1] * 16, now=0.02 * k)
        assert out.actions == [] and np.all(out.command == 0.0) and "16 buttons" in out.refused
    assert np.all(teleop.command(0.2) == 0.0)


@pytest.mark.parametrize("value", [-3e38, 3e38, math.nan, -math.inf, 1.2])
def test_an_axis_beyond_full_travel_is_refused_and_the_command_is_zero(value):
    teleop = JoyTeleop(REMOTE, RANGES)
    out = teleop.update(*remote_joy("L1", ly=0.5), now=0.0)
    assert out.command[0] > 0.0
    axes, buttons = remote_joy("L1", ly=0.5)
    axes[0] = value
    out = teleop.update(axes, buttons, now=0.02)
    assert out.refused.startswith("axis 0") and np.all(out.command == 0.0) and np.all(teleop.command(0.03) == 0.0)


def test_odd_button_values_and_both_ends_of_the_dpad_are_refused():
    teleop = JoyTeleop(REMOTE, RANGES)
    axes, buttons = remote_joy("L1", ly=1.0)
    buttons[REMOTE.buttons["B"]] = 7
    assert "button" in teleop.update(axes, buttons, now=0.0).refused
    assert teleop.update(*remote_joy("up", "down"), now=0.1).refused == "up and down pressed at once"


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=5, max_size=5),
       st.lists(st.integers(-1, 2), min_size=16, max_size=16))
def test_any_message_is_refused_whole_or_plausible(axes, buttons):
    teleop = JoyTeleop(REMOTE, RANGES, chord_frames=1)
    out = teleop.update(axes, buttons, now=0.0)
    if out.refused is not None:
        assert out.actions == [] and np.all(out.command == 0.0)
        return
    assert all(math.isfinite(a) for a in axes) and sum(buttons) <= MAX_BUTTONS and len(out.actions) <= 2


@pytest.mark.integration
@pytest.mark.skipif(not (POLICIES_DIR / "go1_fault_aware").is_dir(), reason="needs the bundle's metadata")
def test_a_rogue_joy_beside_the_remote_never_drives(monkeypatch):
    """The remote (a node /hw_bridge, idle) is followed; a rogue node then publishes deadman + full stick at the
    same rate: /cmd_vel stays zero, the refusals are counted and logged once a second, never per message."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    client = GraphClient.on_free_domain("test_joy_sources")
    teleop = subprocess.Popen(
        [sys.executable, "-m", "impaired_loco_teleop.joy_teleop_node", "--ros-args", "-p", "mapping:=go1_remote"],
        env={**isolated_env(client.domain_id), "PYTHONUNBUFFERED": "1"}, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    remote_node = GraphClient("hw_bridge", domain_id=client.domain_id)
    rogue_node = GraphClient("rogue", domain_id=client.domain_id)
    try:
        cmd = client.record(Twist, "/cmd_vel", RELIABLE_QOS)
        remote_pub = remote_node.publisher(Joy, "/joy")
        idle = Joy(axes=[0.0] * 5, buttons=[0] * 16)
        remote_node.node.create_timer(0.02, lambda: remote_pub.publish(idle))
        assert wait_until(lambda: len(cmd.snapshot()) > 20, 60.0), "no /cmd_vel from joy_teleop"
        rogue_pub = rogue_node.publisher(Joy, "/joy")
        axes, buttons = remote_joy("L1", ly=1.0)
        rogue_node.node.create_timer(0.02, lambda: rogue_pub.publish(Joy(axes=axes, buttons=buttons)))
        start = time.perf_counter()
        time.sleep(4.0)
        during = [m for t, m in cmd.snapshot() if t > start]
        assert len(during) >= 40, f"{len(during)} /cmd_vel in 4 s"
        driven = [m.linear.x for m in during if m.linear.x != 0.0]
        assert not driven, f"{len(driven)} of {len(during)} /cmd_vel carried the rogue's command: {driven[:5]}"
    finally:
        for node in (rogue_node, remote_node, client):
            node.close()
        teleop.send_signal(2)
        out = teleop.communicate(timeout=30)[0]
    assert "following /joy from /hw_bridge" in out, out
    refusals = [line for line in out.splitlines() if "refused /joy" in line and "[" in line]
    assert 1 <= len(refusals) <= 8, out  # ~200 refused messages in 4 s: a line a second at most per cause
    assert "refused /joy messages:" in out and "Traceback" not in out, out


JOY_PUBLISHER = """
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import Joy
rclpy.init()
node = Node("hw_bridge")
pub = node.create_publisher(Joy, "/joy", 10)
msg = Joy(axes=[float(a) for a in {axes}], buttons={buttons})
node.create_timer(0.02, lambda: pub.publish(msg))
rclpy.spin(node)
"""


@pytest.mark.integration
@pytest.mark.skipif(not (POLICIES_DIR / "go1_fault_aware").is_dir(), reason="needs the bundle's metadata")
def test_a_restarted_joy_publisher_is_followed_again_at_once(monkeypatch):
    """The source is a node name: a SIGKILLed remote's endpoint stays on the graph ~20 s, and an endpoint-keyed
    source refused the restarted one (zero command) for that long as a second publisher."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    client = GraphClient.on_free_domain("test_joy_restart")
    env = {**isolated_env(client.domain_id), "PYTHONUNBUFFERED": "1"}
    teleop = subprocess.Popen(
        [sys.executable, "-m", "impaired_loco_teleop.joy_teleop_node", "--ros-args", "-p", "mapping:=go1_remote"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    axes, buttons = remote_joy("L1", ly=1.0)
    script = JOY_PUBLISHER.format(axes=axes, buttons=buttons)
    publishers = []
    try:
        cmd = client.record(Twist, "/cmd_vel", RELIABLE_QOS)

        def driven_since(t0: float) -> bool:
            return any(m.linear.x > 0.0 for t, m in cmd.snapshot() if t > t0)

        publishers.append(subprocess.Popen([sys.executable, "-c", script], env=env))
        assert wait_until(lambda: driven_since(0.0), 60.0), "the remote's stick never drove /cmd_vel"
        publishers[0].kill()
        publishers[0].wait(10)
        assert wait_until(lambda: not driven_since(time.perf_counter() - 0.3), 5.0), "no stop after the kill"
        restarted = time.perf_counter()
        publishers.append(subprocess.Popen([sys.executable, "-c", script], env=env))
        assert wait_until(lambda: driven_since(restarted), 15.0), "the restarted remote was not followed in 15 s"
        print(f"restarted /joy publisher followed after {time.perf_counter() - restarted:.2f} s")
    finally:
        for proc in publishers:
            proc.kill()
            proc.wait(10)
        client.close()
        teleop.send_signal(2)
        out = teleop.communicate(timeout=30)[0]
    assert "Traceback" not in out, out
