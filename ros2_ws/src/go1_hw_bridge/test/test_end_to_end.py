"""go1_emulator + hw_bridge_node + policy_node, as on the robot: three processes over UDP and ROS.

Sequence an operator follows (docs/real_go1.md): the bridge starts in damping, ~/stand_up, policy_node ~/stand
(its ramp starts where the robot stands), bridge ~/enable_commands, policy_node ~/walk with /cmd_vel. With a
random bundle this checks the plumbing; walking is checked only with the trained bundle policies/go1_fault_aware.
Also: SIGKILL of the real policy node against the recording fake Go1: hold within 100 ms, crouch, lie down, damp.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from impaired_loco_ros.qos import RELIABLE_QOS

from hw_bridge_rig import (
    RT,
    FakeGo1,
    Probe,
    descends_the_stop_ladder,
    is_damping,
    random_domain,
    retry_after_rig_stall,
    ros_env,
    stand_up,
    start_bridge,
    stop,
)
from go1_hw_bridge import settings
from impaired_loco import robot_spec as spec
from impaired_loco.policy_bundle import POLICIES_DIR

pytestmark = [pytest.mark.integration, pytest.mark.slow]
TRAINED = POLICIES_DIR / "go1_fault_aware"
WALK_SPEED = 0.5  # m/s asked on /cmd_vel
TRAINED_SPEED = 1.0  # m/s asked of the trained bundle: a fast walk, the torque bound's hardest normal case
WALK_TIME = 8.0  # s
# The walking stack runs as on the robot (docs/real_go1.md): emulator, bridge and policy node at the rig's RT. At
# normal priority, next to CPU burners or a training, the policy node stalled past the bridge's 100 ms command
# watchdog in a busy-core `make test`, and the bridge damped, as it must.


@pytest.fixture(scope="module")
def random_bundle(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bundle") / "random"
    subprocess.run([sys.executable, "-m", "impaired_loco.train.export", str(out)], check=True, capture_output=True)
    return out


def start_policy_node(bundle: Path, domain: int, realtime_priority: int = 0) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "impaired_loco_controller.policy_node", "--ros-args", "-p", f"policy:={bundle}",
         "-p", "autostart:=false", "-p", "stand_duration:=1.0", "-p", f"realtime_priority:={realtime_priority}",
         "-p", "state_timeout:=0.1"],  # its maximum: this machine is shared with a training run
        env=ros_env(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )


def wait_for(probe: Probe, service: str, timeout: float = 60.0) -> None:
    """Call `service` until it succeeds (the policy node needs a while to load torch and see the state)."""
    deadline = time.monotonic() + timeout
    while True:
        response = probe.call(service, timeout=timeout)
        if response.success:
            return
        assert time.monotonic() < deadline, f"{service}: {response.message}"
        time.sleep(0.3)


def hand_over(probe: Probe, timeout: float = 30.0) -> None:
    """Stand with the bridge, then have the policy node stand and the bridge follow it.

    As an operator would: if the policy node damped in between (a state gap over its timeout on this shared
    machine), the bridge refuses its kp-0 commands, and the stand request is repeated.
    """
    stand_up(probe, attempts=3)
    deadline = time.monotonic() + timeout
    while True:
        wait_for(probe, "/policy_node/stand")
        time.sleep(1.5)  # the policy node's stand ramp (1 s) from where the robot already stands
        response = probe.call("/hw_bridge/enable_commands", timeout=timeout)
        if response.success:
            return
        assert time.monotonic() < deadline, f"/hw_bridge/enable_commands: {response.message}"


def drive(probe: Probe) -> None:
    """Hand over to the policy node, walk."""
    hand_over(probe)
    wait_for(probe, "/policy_node/walk", timeout=30.0)


def run_stack(bundle: Path, udp_ports, tmp_path: Path, speed: float = WALK_SPEED) -> tuple[dict, dict[str, str], list[str]]:
    robot_port, local_port = udp_ports
    domain = random_domain()
    summary = tmp_path / "emulator.json"
    emulator = subprocess.Popen(
        (["chrt", "--fifo", str(RT)] if RT else [])
        + [sys.executable, "-m", "go1_hw_bridge.go1_emulator", "--port", str(robot_port), "--summary", str(summary)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    assert "LowCmd on" in emulator.stdout.readline()
    probe = Probe(domain)
    procs = [emulator, start_bridge(robot_port, local_port, domain, f"loop.realtime_priority:={RT}"),
             start_policy_node(bundle, domain, RT)]
    try:
        cmd_vel = probe.node.create_publisher(Twist, "/cmd_vel", RELIABLE_QOS)
        drive(probe)
        twist = Twist()
        twist.linear.x = speed
        start = time.monotonic()
        while time.monotonic() - start < WALK_TIME:
            cmd_vel.publish(twist)
            time.sleep(0.05)
        _, message, values = probe.bridge_status()
    finally:
        # The emulator first, so that its summary is the robot as the walk left it: with the policy node stopped
        # first, the bridge damps after its command timeout and the robot sinks for the second or so the other
        # two take to exit (trained bundle: 0.29 m walking, 0.13 m at the emulator's exit).
        outputs = [stop(proc) for proc in procs]
        probe.close()
    return json.loads(summary.read_text()), values, outputs


def test_plumbing_with_a_random_bundle(random_bundle, udp_ports, tmp_path):
    result, values, outputs = run_stack(random_bundle, udp_ports, tmp_path)
    (tmp_path / "outputs.txt").write_text("\n=====\n".join(outputs))
    for out in outputs:
        assert "Traceback" not in out, out
    # The bridge followed the policy node: hundreds of commands (timing: benchmarks/hw_bridge_bench.py).
    assert int(values["commands_received"]) > 200
    assert np.isfinite(float(values["command_latency_p50_ms"]))
    # A random policy need not walk, and what the robot did decides what the bridge must have done: a trunk tilted
    # past the bridge's limit (60 deg by default; the emulator's maximum over the run, 2 deg either side left to the
    # sampling) is one tilt trip to damping; below it the bridge still follows the policy node. Any other trip
    # (power, a command timeout: the policy node runs at the rig's real-time priority) or an error fails.
    trips = {k: int(values.get(k, 0)) for k in ("tilt_trips", "power_protect_trips", "command_timeouts")}
    tilt, limit = result["max_tilt_deg"], settings.defaults()["safety.tilt_limit_deg"]
    print(f"random policy: max tilt {tilt:.1f} deg, bridge {values['mode']}, trips {trips}")
    if tilt > limit + 2.0:
        assert trips == {"tilt_trips": 1, "power_protect_trips": 0, "command_timeouts": 0}, values["last_event"]
        assert values["mode"] != "command", values["last_event"]
    elif tilt < limit - 2.0:
        assert sum(trips.values()) == 0 and values["mode"] == "command", (tilt, values["last_event"])
    else:
        assert trips["power_protect_trips"] == trips["command_timeouts"] == 0, values["last_event"]
    assert int(values.get("internal_errors", 0)) == 0
    assert result["counters"]["commands"] > 1000


@pytest.mark.skipif(not (TRAINED / "metadata.json").is_file(),
                    reason=f"no trained bundle at {TRAINED}: walking is checked only with the trained policy")
def test_trained_policy_walks_on_the_emulator(udp_ports, tmp_path):
    result, values, _ = run_stack(TRAINED, udp_ports, tmp_path, TRAINED_SPEED)
    limited = int(values.get("safety_torque_limited", 0))
    print(f"trained walk at {TRAINED_SPEED} m/s: {result['displacement_xy']:.2f} m, max tilt "
          f"{result['max_tilt_deg']:.1f} deg; the torque bound acted in {limited} of {values.get('cycles')} cycles")
    assert values["mode"] == "command", values["last_event"]
    assert result["max_tilt_deg"] < 45.0 and result["end_height"] > spec.FALL_HEIGHT
    # Asked 1 m/s for 8 s: at least a third of it, allowing for the turn-in and the sim-to-"real" gap.
    assert result["displacement_xy"] > TRAINED_SPEED * WALK_TIME / 3, result
    # A normal fast walk keeps its gains: the bound for any velocity within the state's error (issue 25) never
    # scaled them, nor moved a target (test_torque_bound_walking: 76 % of the limit at most, in the simulator).
    assert limited == 0, values


def test_sigkill_of_the_policy_node_descends_the_stop_ladder(random_bundle, udp_ports):
    robot_port, local_port = udp_ports
    domain = random_domain()
    fake = FakeGo1(robot_port, RT)
    fake.start()
    probe = Probe(domain)
    # The 100 ms is the bridge's and the node's to keep: as on the robot, at SCHED_FIFO (a busy-core run at normal
    # priority saw the damping reach the fake Go1 1,010 ms after the kill).
    bridge = start_bridge(robot_port, local_port, domain, f"loop.realtime_priority:={RT}")
    policy = start_policy_node(random_bundle, domain, RT)
    try:
        fake.wait_for_commands()

        def attempt() -> dict[str, str] | None:
            drive(probe)  # walking: the policy's gains, not the stand ramp's (the bridge's crouch has those)
            time.sleep(0.5)
            fake.wait_until(time.monotonic())  # the fake Go1 has read what the bridge sent up to now
            return probe.bridge_status()[2] if is_damping(fake.commands[-1][1]) else None

        retry_after_rig_stall(probe, attempt)  # it must walk before the kill
        policy_kp = fake.commands[-1][1].kp[0]
        t_kill = time.monotonic()
        os.kill(policy.pid, signal.SIGKILL)
        # It was the kill: the bridge still sent the policy's commands when it came, then held the last one.
        t_crouch, _ = descends_the_stop_ladder(fake, t_kill, policy_kp)
        assert any(not is_damping(c) for t, c in fake.since(t_kill) if t < t_crouch)
        assert np.all(np.isfinite(fake.commands[-1][1].q[: spec.NUM_JOINTS]))
    finally:
        stop(bridge)
        if policy.poll() is None:  # the test failed before killing it
            policy.kill()
        policy.wait(5)
        probe.close()
        fake.close()
