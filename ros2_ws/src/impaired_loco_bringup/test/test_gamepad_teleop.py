"""A gamepad drives the simulated robot end to end, without a gamepad: a recorded evdev event stream is replayed
through gamepad_node's own decoding path -> /joy -> joy_teleop -> /cmd_vel and the chords -> policy_node ->
sim_bridge. Stand and walk by chord; hold the deadman and push the stick: it walks; release: it stops;
LT+B: damping."""

from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from evdev import InputEvent
from evdev import ecodes as e
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry

from impaired_loco.policy_bundle import POLICIES_DIR
from impaired_loco_teleop.gamepad import AxisRange, write_recording
from impaired_loco_bringup.graph_client import GraphClient, latest_diagnostics, wait_until
from impaired_loco_bringup.processes import NodeSpec, ProcessGroup, isolated_env, log_tail
from impaired_loco_ros.qos import RELIABLE_QOS


pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(not (POLICIES_DIR / "go1_fault_aware").is_dir(), reason="needs the trained bundle")]

XPAD = {c: AxisRange(-32768, 32767) for c in (e.ABS_X, e.ABS_Y, e.ABS_RX, e.ABS_RY)}
XPAD.update({e.ABS_Z: AxisRange(0, 1023), e.ABS_RZ: AxisRange(0, 1023)})
LT_DOWN, LT_UP = (e.EV_ABS, e.ABS_Z, 1023), (e.EV_ABS, e.ABS_Z, 0)
# Stick half up: vx = 1.5 m/s * (0.5 - 0.1) / 0.9 = 0.67 m/s with the Xbox mapping's dead zone.
STICK_HALF_UP, STICK_CENTRE = (e.EV_ABS, e.ABS_Y, -16384), (e.EV_ABS, e.ABS_Y, 0)
WALK_FROM, WALK_TO, DAMP_AT = 9.0, 14.0, 18.0  # s into the recording


def frame(t: float, *changes: tuple[int, int, int]) -> list[InputEvent]:
    """Events stamped `t` and their SYN_REPORT."""
    sec, usec = int(t), int(round((t - int(t)) * 1e6))
    return [InputEvent(sec, usec, *c) for c in changes] + [InputEvent(sec, usec, e.EV_SYN, e.SYN_REPORT, 0)]


def key(code: int, down: bool) -> tuple[int, int, int]:
    return (e.EV_KEY, code, int(down))


def session() -> list:
    """What an operator does, as the kernel would have stamped it (s from the start)."""
    t0 = 1_000_000.0
    events = frame(t0)  # all released
    events += frame(t0 + 3.0, LT_DOWN, key(e.BTN_SOUTH, True))  # LT+A: stand
    events += frame(t0 + 3.3, LT_UP, key(e.BTN_SOUTH, False))
    events += frame(t0 + 7.0, LT_DOWN, key(e.BTN_START, True))  # LT+start: walk
    events += frame(t0 + 7.3, LT_UP, key(e.BTN_START, False))
    events += frame(t0 + WALK_FROM, key(e.BTN_TL, True), STICK_HALF_UP)  # LB held + stick: walk forward
    events += frame(t0 + WALK_TO, key(e.BTN_TL, False))  # deadman released, stick still pushed: stop
    events += frame(t0 + WALK_TO + 1.0, STICK_CENTRE)
    events += frame(t0 + DAMP_AT, LT_DOWN, key(e.BTN_EAST, True))  # LT+B: damping
    events += frame(t0 + DAMP_AT + 0.3, LT_UP, key(e.BTN_EAST, False))
    return events


def test_replayed_gamepad_walks_stops_and_damps_the_simulated_robot(tmp_path, monkeypatch):
    recording = tmp_path / "xbox_session.jsonl"
    write_recording(recording, "Microsoft X-Box One S pad", "xbox", XPAD, session())
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    client = GraphClient.on_free_domain("test_gamepad")
    group = ProcessGroup(env=isolated_env(client.domain_id), log_dir=tmp_path / "logs")

    def logs() -> str:
        return "\n".join(f"--- {r.spec_name}:\n{log_tail(r, 20)}" for r in group.running)

    try:
        odom = client.record(Odometry, "/odom")
        cmd = client.record(Twist, "/cmd_vel", RELIABLE_QOS)
        diagnostics = client.record(DiagnosticArray, "/diagnostics", RELIABLE_QOS)
        group.start(NodeSpec("go1_sim_bridge", "sim_bridge_node", "sim_bridge.yaml"))
        group.start(NodeSpec("impaired_loco_controller", "policy_node", "policy_node.yaml",
                             {"stand_duration": 1.0, "state_timeout": 0.1}))
        group.start(NodeSpec("impaired_loco_teleop", "joy_teleop", "joy_teleop.yaml", {"mapping": "xbox"}))
        assert not client.wait_for_nodes(["sim_bridge", "policy_node", "joy_teleop"], 60.0), logs()

        def policy_state() -> str | None:
            values = latest_diagnostics(diagnostics, "policy_node")
            return values["state"] if values else None

        assert wait_until(lambda: policy_state() == "passive", 60.0), logs()
        group.start(NodeSpec("impaired_loco_teleop", "gamepad_node", "gamepad_node.yaml",
                             {"replay": str(recording)}))
        assert wait_until(lambda: policy_state() == "walk", 30.0), f"stand/walk chords\n{logs()}"

        def driving() -> bool:
            return any(m.linear.x > 0.5 for _, m in cmd.snapshot())

        assert wait_until(driving, 15.0), f"no stick command\n{logs()}"
        start = next(t for t, m in cmd.snapshot() if m.linear.x > 0.5)
        expected = 1.5 * (0.5 - 0.1) / 0.9
        assert wait_until(lambda: cmd.latest().linear.x == 0.0, 15.0), "deadman released: zero"
        stop = next(t for t, m in cmd.snapshot() if t > start and m.linear.x == 0.0)
        held = [m.linear.x for t, m in cmd.snapshot() if start <= t < stop]
        assert np.allclose(held, expected, atol=0.01), "the command while the deadman was held"

        # This process receives /odom in bursts on a loaded machine: wait for a sample past the release.
        assert wait_until(lambda: odom.snapshot() and odom.snapshot()[-1][0] >= stop, 15.0), "odom after the release"
        x = [(t, m.pose.pose.position.x, m.twist.twist.linear.x) for t, m in odom.snapshot()]
        x_start = next(p for t, p, _ in x if t >= start)
        x_stop = next(p for t, p, _ in x if t >= stop)
        assert x_stop - x_start > 1.0, f"walked only {x_stop - x_start:.2f} m in {stop - start:.1f} s"

        assert wait_until(lambda: policy_state() == "damping", 15.0), f"LT+B chord\n{logs()}"
        assert wait_until(lambda: odom.snapshot()[-1][0] > stop + 3.0, 15.0), "odom after the release"
        settled = [vx for t, _, vx in ((t, m.pose.pose.position.x, m.twist.twist.linear.x) for t, m in odom.snapshot())
                   if stop + 1.5 <= t < stop + 3.0]
        assert settled and abs(np.mean(settled)) < 0.15, "stopped after the release"
    finally:
        client.close()
        group.stop()
