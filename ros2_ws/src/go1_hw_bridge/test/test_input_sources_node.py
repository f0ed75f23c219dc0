"""hw_bridge_node as a process against the fake Go1: one source per input (issue 25).

A rogue /faults publisher is refused (the fault manager's are applied); the network latches an e-stop but only the
operator's device releases it (the console, the remote's chord held alone); a corrupt remote frame gives a
released /joy, not full stick or every button; use_sim_time is refused at start-up, and every parameter set from
a foreign node at run time.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from impaired_loco_interfaces.msg import FaultState
from impaired_loco_ros.qos import FAULTS_QOS
from impaired_loco_ros.sources import FOREIGN, SEVERAL, UNLISTED
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import Joy

from hw_bridge_rig import Probe, random_domain, ros_env, start_bridge, stand_up, stop
from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode

from go1_hw_bridge import remote, settings

pytestmark = [pytest.mark.integration, pytest.mark.slow]
FR_HIP = spec.resolve_joint("FR_hip").index
FL_CALF = spec.resolve_joint("FL_calf").index


def fault(joint: int, mode: int, lock: float, probe: Probe) -> FaultState:
    msg = FaultState()
    msg.lock_position[:] = math.nan
    msg.mode[joint], msg.lock_position[joint] = mode, lock
    msg.header.stamp = msg.onset[joint] = probe.node.get_clock().now().to_msg()
    return msg


def test_faults_from_any_node_but_the_fault_manager_are_refused(rig):
    fake, probe, launch, _ = rig
    bridge = launch()
    stand_up(probe)
    # The rogue: FR_hip held at 0.5 rad with kp 300, repeated at 10 Hz from the probe's own node.
    rogue = probe.node.create_publisher(FaultState, "/faults", FAULTS_QOS)
    lock = fault(FR_HIP, FaultMode.LOCKED, 0.5, probe)
    t_rogue = time.monotonic()
    timer = probe.node.create_timer(0.1, lambda: rogue.publish(lock))

    def refused(values: dict[str, str]) -> int:
        return sum(int(values.get(f"faults_{cause}", 0)) for cause in (FOREIGN, SEVERAL, UNLISTED))

    # Three seconds of refusals (30 messages): enough to see that they are logged at most once a second per cause.
    _, message, values = probe.wait_bridge_status(lambda _l, _m, v: refused(v) >= 30, timeout=30.0)
    assert values["active_faults"] == "none" and values["mode"] == "hold", message
    assert "/hw_bridge_probe" in values["faults_publishers"]
    fake.wait_until(time.monotonic())
    held = [c for _, c in fake.since(time.monotonic() - 1.0)]
    assert held and all(c.kp[FR_HIP] == spec.STAND_KP for c in held), "the rogue's lock reached the motor"
    probe.node.destroy_timer(timer)
    probe.node.destroy_publisher(rogue)

    # The fault manager (a node of that name) is followed once it is the topic's one publisher.
    manager = rclpy.create_node("fault_manager", context=probe.context)
    publisher = manager.create_publisher(FaultState, "/faults", FAULTS_QOS)
    zero = fault(FL_CALF, FaultMode.ZERO_TORQUE, math.nan, probe)
    manager.create_timer(0.5, lambda: publisher.publish(zero))  # the fault manager's 2 Hz
    probe.executor.add_node(manager)
    _, message, values = probe.wait_bridge_status(lambda _l, _m, v: v["active_faults"] != "none", timeout=30.0)
    assert values["active_faults"] == "FL_calf zero_torque", message
    fake.wait_until(time.monotonic())
    cmd = fake.commands[-1][1]
    assert cmd.kp[FL_CALF] == 0.0 and cmd.kp[FR_HIP] == spec.STAND_KP
    # Every refusal counted, the log rate-limited: the first of each cause, then at most one line a second per
    # cause (impaired_loco.refusals), each naming the count since the line before.
    total, seconds = refused(probe.bridge_status()[2]), time.monotonic() - t_rogue
    lines = [line for line in stop(bridge).splitlines() if "refused /faults" in line]
    causes = {line.split("refused /faults [", 1)[1].split("]", 1)[0] for line in lines}
    print(f"{total} /faults refused over {seconds:.1f} s, {len(lines)} log lines, causes {sorted(causes)}")
    assert any("/hw_bridge_probe" in line for line in lines), lines
    assert len(lines) <= len(causes) * (math.ceil(seconds) + 1) and len(lines) < total / 3, lines


def test_the_network_latches_an_estop_but_only_the_console_releases_it(rig, tmp_path):
    fake, probe, launch, _ = rig
    socket_path = tmp_path / "console.sock"
    launch(f"inputs.console_socket:={socket_path}")  # the default authority: console
    stand_up(probe)
    assert probe.call("/estop").success
    refused = probe.call("/estop_reset")
    assert not refused.success and "go1_estop_release" in refused.message, refused.message
    level, message, values = probe.bridge_status()
    assert values["estop"] == "true" and int(values["refused_estop_resets"]) >= 1, message
    stood = probe.call("/hw_bridge/stand_up")
    assert not stood.success and "go1_estop_release" in stood.message
    release = subprocess.run([sys.executable, "-m", "go1_hw_bridge.console", "--socket", str(socket_path)],
                             capture_output=True, text=True, timeout=60, env=ros_env(0))
    assert release.returncode == 0 and release.stdout.startswith("released:"), release
    probe.wait_bridge_status(lambda _l, _m, v: v["estop"] == "false")
    assert probe.call("/hw_bridge/stand_up").success


def test_the_remote_releases_an_estop_only_with_its_chord_held_alone_and_corrupt_frames_read_released(rig):
    fake, probe, launch, _ = rig
    launch("inputs.estop_reset_authority:=[remote]")
    probe.count(Joy, "/joy")
    assert probe.call("/estop").success

    def joy_after(raw: bytes) -> Joy:
        """The first /joy published once the fake carries `raw` (and a few more, to be past the switch)."""
        fake.set_remote(raw)
        start = probe.counts["/joy"]
        deadline = time.monotonic() + 10.0
        while probe.counts["/joy"] < start + 10:
            assert time.monotonic() < deadline, "no /joy"
            time.sleep(0.02)
        return probe.latest["/joy"]

    every_button = b"\x55\x51" + (0xFFFF).to_bytes(2, "little") + bytes(36)
    msg = joy_after(every_button)
    assert list(msg.buttons) == [0] * 16 and list(msg.axes) == [0.0] * 5
    huge = remote.encode(remote.RemoteState(lx=-3e38, buttons=frozenset({"L1"})))
    msg = joy_after(huge)
    assert list(msg.axes) == [0.0] * 5 and list(msg.buttons) == [0] * 16, "lx = -3e38 is not full stick"
    time.sleep(1.5)  # longer than the hold: the corrupt frames carried the chord's buttons too
    level, message, values = probe.bridge_status()
    assert values["estop"] == "true" and int(values["remote_refused_frames"]) >= 20, message
    joy_after(remote.encode(remote.RemoteState(buttons=frozenset({"L2", "select", "L1"}))))  # not alone
    time.sleep(1.5)
    assert probe.bridge_status()[2]["estop"] == "true"
    held = time.monotonic()
    joy_after(remote.encode(remote.RemoteState(buttons=frozenset({"L2", "select"}))))
    probe.wait_bridge_status(lambda _l, _m, v: v["estop"] == "false", timeout=10.0)
    assert time.monotonic() - held >= 1.0, "released before the chord was held 1 s"
    # The remote's own e-stop, L2+B, latches from the bridge itself (no /joy, no teleop in between).
    joy_after(remote.encode(remote.RemoteState(buttons=frozenset({"L2", "B", "L1"}))))
    probe.wait_bridge_status(lambda _l, _m, v: v["estop"] == "true", timeout=10.0)


def test_use_sim_time_on_the_robot_is_refused_at_start(udp_ports):
    robot_port, local_port = udp_ports
    proc = start_bridge(robot_port, local_port, random_domain(), "use_sim_time:=true")
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, out
    fatal = [line for line in out.splitlines() if "FATAL" in line]
    assert len(fatal) == 1 and "use_sim_time" in fatal[0] and "Traceback" not in out, out


def changed(value):
    """Another value of the same ROS type (what a foreign node would try)."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return value * 2.0 + 1.0
    if isinstance(value, str):
        return value + "_x"
    return [changed(v) for v in value] if value else value


def test_every_parameter_set_from_a_foreign_node_is_refused(rig):
    fake, probe, launch, _ = rig
    launch()
    client = AsyncParameterClient(probe.node, "/hw_bridge")
    assert client.wait_for_services(timeout_sec=30.0)
    names = [*settings.defaults(), "use_sim_time"]

    def values() -> list:
        future = client.get_parameters(names)
        deadline = time.monotonic() + 30.0
        while not future.done():
            assert time.monotonic() < deadline, "get_parameters did not answer"
            time.sleep(0.01)
        return [parameter_value_to_python(v) for v in future.result().values]

    before = values()
    attempts = [Parameter(name, value=changed(value)) for name, value in zip(names, before) if changed(value) != value]
    assert len(attempts) >= len(names) - 2  # empty lists aside, every one
    future = client.set_parameters(attempts)
    deadline = time.monotonic() + 30.0
    while not future.done():
        assert time.monotonic() < deadline, "set_parameters did not answer"
        time.sleep(0.01)
    results = future.result().results
    accepted = [p.name for p, r in zip(attempts, results) if r.successful]
    assert not accepted, f"set from a foreign node: {accepted}"
    sim_time = next(r for p, r in zip(attempts, results) if p.name == "use_sim_time")
    assert "start-up" in sim_time.reason
    assert values() == before
    level, message, status = probe.bridge_status()
    assert status["mode"] == "damping" and np.isfinite(float(status["state_age_s"])), message
