"""Integration tests of the runtime: the real executables as processes on a private ROS graph.

Each test starts what it needs (sim_bridge_node, policy_node, fault_manager) with a random ROS_DOMAIN_ID and
LOCALHOST discovery, talks to them through GraphClient, and stops every process on the way out.
"""

from __future__ import annotations

import json
import math
import os
import pty
import signal
import subprocess
import sys
import termios
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from impaired_loco_interfaces.msg import JointCommand, JointStatusEstimate, LowState
from impaired_loco_interfaces.srv import InjectFault
from nav_msgs.msg import Odometry

from impaired_loco import robot_spec as spec
from impaired_loco.policy_bundle import POLICIES_DIR
from impaired_loco.train.export import export_random_bundle
from impaired_loco_bringup.graph_client import (
    GraphClient,
    GraphError,
    damped_on_stale_input,
    latest_diagnostics,
    wait_for_walk,
    wait_until,
)
from impaired_loco_bringup.processes import (
    REALTIME_PRIORITY,
    NodeSpec,
    ProcessGroup,
    executable_path,
    isolated_env,
    log_tail,
    realtime_available,
)
from impaired_loco_ros.qos import RELIABLE_QOS
from terminal import end_terminal, read_terminal

pytestmark = pytest.mark.integration

TRAINED = POLICIES_DIR / "go1_fault_aware"
STAND_S = 1.0  # short stand-up ramp: the tests are about what comes after
# The sim bridge and the policy node run SCHED_FIFO where allowed, as on a robot: the test machine may be busy
# training, and a physics or policy thread that waits 50+ ms for a core looks like a dead sensor.
RT = REALTIME_PRIORITY if realtime_available() else 0
# Tests about something other than staleness allow the longest state gap the node accepts (0.1 s), so
# that a loaded machine without real-time rights does not trip them.
TOLERANT = {"state_timeout": 0.1}


@pytest.fixture(scope="module")
def random_bundle(tmp_path_factory) -> Path:
    return export_random_bundle(tmp_path_factory.mktemp("bundles") / "random_fault_aware")


class Stack:
    """Processes of one test plus a client on their private graph."""

    def __init__(self, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
        # The client in this process must discover like the children: this host only, on their domain.
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.client = GraphClient.on_free_domain("test_client")
        self.group = ProcessGroup(env=isolated_env(self.client.domain_id), log_dir=tmp_path / "logs")

    def sim(self, **params):
        return self.group.start(NodeSpec("go1_sim_bridge", "sim_bridge_node", "sim_bridge.yaml", params,
                                         realtime_priority=RT))

    def policy(self, policy: Path | str, **params):
        params = {"policy": str(policy), "stand_duration": STAND_S, "realtime_priority": RT, **params}
        return self.group.start(NodeSpec("impaired_loco_controller", "policy_node", "policy_node.yaml", params))

    def fault_manager(self):
        return self.group.start(NodeSpec("impaired_loco_controller", "fault_manager", "fault_manager.yaml"))

    def logs(self) -> str:
        return "\n".join(f"--- {r.spec_name} (exit {r.process.poll()}):\n{log_tail(r, 30)}" for r in self.group.running)

    def close(self) -> None:
        self.client.close()
        self.group.stop()


@pytest.fixture
def stack(tmp_path, monkeypatch):
    s = Stack(tmp_path, monkeypatch)
    try:
        yield s
    finally:
        s.close()


def wait_walking(stack: Stack, diagnostics, timeout: float = 30.0) -> None:
    """Until /diagnostics of the policy node says walk."""
    try:
        wait_for_walk(diagnostics, timeout, stack.group.failure)
    except GraphError as exc:
        pytest.fail(f"{exc}\n{stack.logs()}")


def policy_diagnostics(stack: Stack):
    return stack.client.record(DiagnosticArray, "/diagnostics", RELIABLE_QOS)


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def is_damping(msg: JointCommand) -> bool:
    kp, kd, tau = (np.asarray(v) for v in (msg.kp, msg.kd, msg.tau))
    return bool(np.all(kp == 0.0) and np.allclose(kd, spec.DAMPING_KD) and np.all(tau == 0.0))


def test_policy_loop_runs_at_50_hz_with_the_sim_bridge(stack, random_bundle):
    commands = stack.client.record(JointCommand, "/joint_commands")
    status = stack.client.record(JointStatusEstimate, "/joint_status", RELIABLE_QOS)
    diagnostics = policy_diagnostics(stack)
    stack.sim()
    stack.policy(random_bundle, autostart=True, **TOLERANT)
    wait_walking(stack, diagnostics)
    commands.clear()
    assert wait_until(lambda: len(commands.snapshot()) >= 250, 30.0), stack.logs()
    # The node's own stamps, not this process's receipt times: a busy test process receives in bursts and may
    # drop best-effort samples, neither of which says anything about the node's loop.
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in commands.snapshot()])
    period = float(np.median(np.diff(stamps)))
    assert period == pytest.approx(spec.CONTROL_DT, abs=1e-3), f"/joint_commands every {period * 1e3:.2f} ms"
    last = commands.latest()
    np.testing.assert_allclose(last.kp, spec.POLICY_KP)  # the bundle's walking gains
    np.testing.assert_array_equal(last.dq, 0.0)
    estimate = status.latest()
    assert estimate is not None and len(estimate.probability) == 13 and len(estimate.latent) == 8
    # The node must estimate the joint status, never read the true faults.
    readers = {info.node_name for info in stack.client.node.get_subscriptions_info_by_topic("/faults")}
    # (The policy node's side node for /cmd_vel, impaired_loco_ros.polled_topic, is no exception.)
    assert not any(name.startswith("policy_node") for name in readers) and "sim_bridge" in readers, readers
    assert abs(sum(estimate.probability) - 1.0) < 1e-4
    # status and confidence are the diagnosis filter's (an average over steps), not this step's argmax.
    assert 0.0 < estimate.confidence <= 1.0 and (estimate.status == 0) == (estimate.impaired_joint == "")


def _freeze(stack: Stack, sim, states, seconds: float) -> float:
    """SIGSTOP the sim bridge for about `seconds`; returns the receipt time of the last state before it."""
    os.kill(sim.process.pid, signal.SIGSTOP)  # the state source freezes: no more /low_state
    try:
        time.sleep(seconds)
    finally:
        os.kill(sim.process.pid, signal.SIGCONT)
    return states.snapshot()[-1][0]


def test_short_state_gap_holds_the_last_command_and_walks_on(stack, random_bundle):
    states = stack.client.record(LowState, "/low_state")
    commands = stack.client.record(JointCommand, "/joint_commands")
    diagnostics = policy_diagnostics(stack)
    sim = stack.sim()
    # The longest hold the node allows, so that a busy machine oversleeping the freeze does not damp.
    stack.policy(random_bundle, autostart=True, state_damp_timeout=0.5)
    wait_walking(stack, diagnostics)
    assert wait_until(lambda: len(commands.snapshot()) > 10, 10.0)
    _freeze(stack, sim, states, 0.12)
    assert wait_until(lambda: "fresh again" in stack.logs(), 10.0), stack.logs()
    assert "holding the last command" in stack.logs()
    assert not any(is_damping(m) for _, m in commands.snapshot()), f"damped on a short gap\n{stack.logs()}"
    commands.clear()
    assert wait_until(lambda: len(commands.snapshot()) > 10, 10.0)
    np.testing.assert_allclose(commands.latest().kp, spec.POLICY_KP)  # walking on


def test_long_state_gap_holds_then_damps_and_stays_damped(stack, random_bundle):
    states = stack.client.record(LowState, "/low_state")
    commands = stack.client.record(JointCommand, "/joint_commands")
    diagnostics = policy_diagnostics(stack)
    sim = stack.sim()
    stack.policy(random_bundle, autostart=True)
    wait_walking(stack, diagnostics)
    assert wait_until(lambda: len(commands.snapshot()) > 10, 10.0)
    frozen_at = time.time()  # the clock of the nodes' stamps
    last_state = _freeze(stack, sim, states, 1.0)
    after = [(t, m) for t, m in commands.snapshot() if t > last_state]
    first_damping = next((t for t, m in after if is_damping(m)), None)
    assert first_damping is not None, f"no damping command after the state stopped\n{stack.logs()}"
    # The rung below damping: the last walking command repeated for the ~200 ms between state_timeout (50 ms)
    # and state_damp_timeout (250 ms), after the steps that still had a fresh state.
    held = [m for t, m in after if t < first_damping][-5:]
    assert len(held) == 5 and all(np.array_equal(m.q, held[0].q) and not is_damping(m) for m in held), stack.logs()
    # How long after the last state the damping came, by the nodes' own stamps (both wall clock, at publish):
    # state_damp_timeout, and at most one control period (20 ms) and some scheduling slack more.
    last_stamp = max(stamp_s(m) for _, m in states.snapshot() if stamp_s(m) < frozen_at + 0.5)  # frozen for 1 s
    damping = next(m for _, m in commands.snapshot() if stamp_s(m) > last_stamp and is_damping(m))
    delay = stamp_s(damping) - last_stamp
    print(f"damping {1e3 * delay:.1f} ms after the last state (state_damp_timeout 250 ms)")
    assert 0.25 <= delay <= 0.25 + 0.02 + 0.03, f"damped {1e3 * delay:.0f} ms after the last state\n{stack.logs()}"
    early = [m for t, m in commands.snapshot() if t < last_state and is_damping(m)]
    assert not early, "damped before the state stopped"
    # State is back, autostart is on: the node must still not stand up by itself.
    assert wait_until(lambda: states.snapshot()[-1][0] > time.perf_counter() - 0.05, 5.0)
    commands.clear()
    assert wait_until(lambda: len(commands.snapshot()) > 20, 10.0)
    assert all(is_damping(m) for _, m in commands.snapshot())
    assert "state_damp_timeout 250 ms); call ~/stand to recover" in stack.logs()


def test_non_finite_cmd_vel_is_rejected_as_zero(stack, random_bundle):
    diagnostics = policy_diagnostics(stack)
    stack.sim()
    policy = stack.policy(random_bundle, autostart=True, **TOLERANT)
    wait_walking(stack, diagnostics)
    pub = stack.client.publisher(Twist, "/cmd_vel")
    assert stack.client.wait_for_subscribers(pub)

    def command_shown(expected: list[float]):
        def check() -> bool:
            values = latest_diagnostics(diagnostics, "policy_node")
            return values is not None and np.allclose(json.loads(values["command"]), expected)
        return check

    def send_until(vx: float, shown, timeout: float = 15.0) -> bool:
        """Publish vx at 10 Hz until the node's /diagnostics show `shown` (1 Hz), or the timeout."""
        deadline = time.monotonic() + timeout
        msg = Twist()
        msg.linear.x = vx
        while time.monotonic() < deadline:
            pub.publish(msg)
            if shown():
                return True
            time.sleep(0.1)
        return False

    assert send_until(0.7, command_shown([0.7, 0.0, 0.0])), stack.logs()
    assert send_until(math.nan, command_shown([0.0, 0.0, 0.0])), "NaN /cmd_vel did not zero the command"
    values = latest_diagnostics(diagnostics, "policy_node")
    assert values["state"] == "walk" and policy.process.poll() is None
    assert "rejected /cmd_vel (nan, 0.0, 0.0): not finite" in log_tail(policy, 100)
    assert "Traceback" not in log_tail(policy, 200)


def test_invalid_state_transitions_are_refused(stack, random_bundle):
    diagnostics = policy_diagnostics(stack)
    stack.sim()
    stack.policy(random_bundle, **TOLERANT)  # no autostart: the operator drives every transition

    def policy_has_state() -> bool:
        values = latest_diagnostics(diagnostics, "policy_node")
        return values is not None and float(values["state_age_ms"]) < 100.0

    assert wait_until(policy_has_state, 30.0), stack.logs()
    c = stack.client
    ok, msg = c.policy_state("walk", timeout=20.0)
    assert not ok and "~/stand first" in msg
    ok, msg = c.policy_state("stand")
    assert ok, msg
    ok, msg = c.policy_state("walk")
    assert not ok and "standing" in msg  # the ramp has not finished
    # Accepted once the ramp is done (STAND_S, longer if a busy machine made the node hold on the way up).
    assert wait_until(lambda: c.policy_state("walk")[0], 20.0), stack.logs()
    ok, msg = c.policy_state("passive")
    assert not ok and "~/damp first" in msg
    assert c.policy_state("damp")[0]
    assert c.policy_state("passive")[0]


def test_parameters_are_read_only_in_the_running_process(stack, random_bundle):
    """The process as launched (test_read_only_parameters.py covers every parameter of every node in-process)."""
    stack.policy(random_bundle)
    values = {"cmd_vel_timeout": 1e6, "stand_duration": 1e-6, "policy": "other", "use_sim_time": True}
    results = stack.client.set_parameters("/policy_node", values)
    assert not any(r.successful for r in results), [r.reason for r in results]
    assert stack.client.get_parameters("/policy_node", list(values)) == {
        "cmd_vel_timeout": 0.5, "stand_duration": STAND_S, "policy": str(random_bundle), "use_sim_time": False}


def test_missing_bundle_exits_with_a_clear_message(tmp_path):
    env = isolated_env()
    cmd = NodeSpec("impaired_loco_controller", "policy_node", params={"policy": str(tmp_path / "nothing")}).command()
    result = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode != 0
    assert "no policy bundle at" in result.stderr and "Traceback" not in result.stderr + result.stdout


def test_mismatched_bundle_exits_with_a_clear_message(tmp_path, random_bundle):
    import shutil

    bad = tmp_path / "mismatched"
    shutil.copytree(random_bundle, bad)
    meta = json.loads((bad / "metadata.json").read_text())
    meta["joint_names"] = list(reversed(meta["joint_names"]))
    (bad / "metadata.json").write_text(json.dumps(meta))
    cmd = NodeSpec("impaired_loco_controller", "policy_node", params={"policy": str(bad)}).command()
    result = subprocess.run(cmd, env=isolated_env(), capture_output=True, text=True, timeout=60)
    assert result.returncode != 0
    assert "mismatched: joint_names" in result.stderr and "Traceback" not in result.stderr + result.stdout


class Stalled(Exception):
    """The policy node damped on a stale input: a state gap past state_damp_timeout, not what a test is about."""


def _walk_1_mps_then_lose_a_calf(stack: Stack) -> None:
    odom = stack.client.record(Odometry, "/odom")
    diagnostics = policy_diagnostics(stack)
    stack.sim()
    stack.fault_manager()
    stack.policy(TRAINED, autostart=True, **TOLERANT)

    def check_stall() -> None:
        if stall := damped_on_stale_input(diagnostics):
            raise Stalled(stall)

    try:
        wait_for_walk(diagnostics, 30.0, stack.group.failure)
    except GraphError as exc:
        check_stall()
        pytest.fail(f"{exc}\n{stack.logs()}")
    pub = stack.client.publisher(Twist, "/cmd_vel")
    assert stack.client.wait_for_subscribers(pub)

    def drive(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msg = Twist()
            msg.linear.x = 1.0
            pub.publish(msg)
            check_stall()
            time.sleep(0.1)

    try:
        drive(2.0)  # accelerate
        start = time.perf_counter()
        drive(4.0)
        window = [m for t, m in odom.snapshot() if t >= start]
        speed = np.mean([m.twist.twist.linear.x for m in window])
        assert speed >= 0.8, f"mean forward speed {speed:.2f} m/s on a 1.0 m/s command"

        request = InjectFault.Request(joint="FL_calf", mode="zero_torque")
        response = stack.client.call(InjectFault, "/inject_fault", request)
        assert response.success, response.message
        fault_at = time.perf_counter()
        drive(6.0)
        after = [m for t, m in odom.snapshot() if t >= fault_at]
        heights = np.array([m.pose.pose.position.z for m in after])
        assert heights.min() > spec.FALL_HEIGHT, f"trunk fell to {heights.min():.3f} m after the fault"
        values = latest_diagnostics(diagnostics, "policy_node")
        assert values["state"] == "walk", f"not walking after the fault: {values}"
        moved = after[-1].pose.pose.position.x - after[0].pose.pose.position.x
        assert moved > 0.5, f"only {moved:.2f} m forward in 6 s after the fault"
    except AssertionError:
        time.sleep(1.5)  # a damping in the last second is in the node's next diagnostics (1 Hz)
        check_stall()
        raise


@pytest.mark.skipif(not TRAINED.is_dir(), reason=f"no trained bundle at {TRAINED} yet (make train); not faked")
def test_trained_bundle_tracks_1_mps_and_survives_a_calf_failure(tmp_path, monkeypatch):
    """Walks at 1 m/s, then loses FL_calf and walks on. On a busy machine the sim bridge's state stream has
    stopped for 264-276 ms (cause not found; docs/runtime_controller.md), and the node then damps, by design: that
    run is made once more in a fresh stack, with what it said printed. Any other failure fails at once."""
    for attempt in (1, 2):
        stack = Stack(tmp_path / f"attempt_{attempt}", monkeypatch)
        try:
            _walk_1_mps_then_lose_a_calf(stack)
            return
        except Stalled as stall:
            assert attempt == 1, f"the policy node damped on a stale input in both attempts: {stall}"
            print(f"attempt {attempt}: {stall}; once more in a fresh stack")
        finally:
            stack.close()


def test_demo_runs_end_to_end(tmp_path, random_bundle):
    """The demo with a random bundle (plumbing: it falls, but every step must run and the report come out)."""
    policy = TRAINED if TRAINED.is_dir() else random_bundle
    cmd = [sys.executable, "-m", "impaired_loco_bringup.demo", "--policy", str(policy), "--duration", "12",
           "--out", str(tmp_path / "demo")]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    out = result.stdout + result.stderr
    assert result.returncode == 0, out
    assert "distance" in out and "RMSE before" in out and "estimator says" in out
    bags = list((tmp_path / "demo").glob("*/bag/metadata.yaml"))
    assert len(bags) == 1, out
    assert list((tmp_path / "demo").glob("*/report.png")), out
    assert "Traceback" not in out


@pytest.mark.parametrize("stop", ["x", "SIGTERM"])
def test_teleop_keyboard_in_a_terminal(stack, stop):
    cmd_vel = stack.client.record(Twist, "/cmd_vel", RELIABLE_QOS)
    exe = str(executable_path("impaired_loco_teleop", "teleop_keyboard"))
    pid, fd = pty.fork()
    if pid == 0:  # the child: teleop on the pty, on the test's private domain
        os.execve(exe, [exe], stack.group.env)
    try:
        assert wait_until(lambda: cmd_vel.snapshot(), 20.0), "teleop published nothing"
        # The steady rate, measured before any key (each key press publishes once more on top of it), from the
        # median gap between arrivals: a reliable subscription that matches late gets its first messages in a
        # burst, which read 12.1 Hz as a mean over 1.5 s in a clean-clone run.
        time.sleep(2.0)
        stamps = [t for t, _ in cmd_vel.snapshot()]
        rate = 1.0 / float(np.median(np.diff(stamps)))
        assert 8.0 <= rate <= 12.0, f"/cmd_vel at {rate:.1f} Hz (median gap)"
        mode = termios.tcgetattr(fd)[3]
        assert not mode & termios.ICANON and not mode & termios.ECHO, "terminal not in raw mode"
        for key in b"wwwaq":
            os.write(fd, bytes([key]))
        screen = read_terminal(fd, 1.5).decode(errors="replace")
        last = cmd_vel.latest()
        assert (last.linear.x, last.linear.y, last.angular.z) == (0.3, 0.1, 0.1)
        assert "vx +0.30 m/s  vy +0.10 m/s  yaw +0.10 rad/s" in screen
        if stop == "x":
            os.write(fd, b"x")
        else:
            os.kill(pid, signal.SIGTERM)
        read_terminal(fd, 2.0)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 0
        mode = termios.tcgetattr(fd)[3]
        assert mode & termios.ICANON and mode & termios.ECHO, "terminal not restored"
        assert wait_until(lambda: cmd_vel.latest().linear.x == 0.0, 5.0), "no zero command on the way out"
    finally:
        end_terminal(pid, fd)


def test_teleop_keyboard_refuses_a_non_terminal():
    exe = str(executable_path("impaired_loco_teleop", "teleop_keyboard"))
    result = subprocess.run([exe], stdin=subprocess.DEVNULL, capture_output=True, text=True, env=isolated_env(),
                            timeout=60)
    assert result.returncode == 2 and "stdin is not a terminal" in result.stderr
