"""The simulation runtime as real processes: sim_bridge_node, fault_manager, trial_recorder, trial_report.

Each test starts the installed executables (where `ros2 run` finds them) on a random ROS_DOMAIN_ID restricted to
this host, talks to them from an rclpy node in this process, and stops them with SIGINT.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")
from ament_index_python import get_package_prefix  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from impaired_loco_interfaces.msg import (  # noqa: E402
    FaultState,
    FootContacts,
    JointCommand,
    JointStatusEstimate,
    LowState,
)
from impaired_loco_interfaces.srv import InjectFault  # noqa: E402
from impaired_loco_ros.qos import FAULTS_QOS, RELIABLE_QOS, SENSOR_QOS  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402

from impaired_loco import robot_spec as spec  # noqa: E402
from impaired_loco.stop_ladder import LadderConfig  # noqa: E402
from impaired_loco_recording.trial_report import SETTLE_S  # noqa: E402
from impaired_loco_bringup.processes import REALTIME_PRIORITY, free_domain_id, realtime_available  # noqa: E402

pytestmark = pytest.mark.integration


def executable(package: str, name: str) -> str:
    return str(Path(get_package_prefix(package)) / "lib" / package / name)


class Stack:
    """This test's ROS side: one node on the test's domain, and the processes it started."""

    def __init__(self, domain: int) -> None:
        self.domain = domain
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("test_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.procs: list[subprocess.Popen] = []

    def start(self, package: str, exe: str, *ros_args: str, log: Path, realtime: bool = False) -> subprocess.Popen:
        """realtime: under `chrt --fifo` where this user may, as the CLI's bringup and the demo start the sim bridge."""
        cmd = [executable(package, exe)] + (["--ros-args", *ros_args] if ros_args else [])
        if realtime and realtime_available():
            cmd = ["chrt", "--fifo", str(REALTIME_PRIORITY), *cmd]
        out = log.open("w")
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append(proc)
        return proc

    def spin_until(self, condition, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return condition()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def stop(self, proc: subprocess.Popen, timeout: float = 10.0) -> int:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            return proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise

    def close(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self.executor.shutdown(timeout_sec=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def stack(monkeypatch):
    domain = free_domain_id()
    # Children inherit these; this process's own participant reads the discovery range at init.
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    g = Stack(domain)
    yield g
    g.close()


def _diagnostics(values: list) -> dict[str, dict[str, str]]:
    return {s.name: {kv.key: kv.value for kv in s.values} for msg in values for s in msg.status}


# --- sim bridge ------------------------------------------------------------------------------------------------
def test_sim_bridge_publishes_low_state_at_250_hz_and_the_standard_topics_at_their_rate(stack, tmp_path):
    low, joints = [], []
    got = {"/imu/data": 0, "/foot_contacts": 0, "/odom": 0}
    node = stack.node
    node.create_subscription(LowState, "/low_state", lambda m: low.append((time.monotonic(), m)), SENSOR_QOS)
    node.create_subscription(JointState, "/joint_states", joints.append, SENSOR_QOS)
    for topic, kind in (("/imu/data", Imu), ("/foot_contacts", FootContacts), ("/odom", Odometry)):
        node.create_subscription(kind, topic, lambda m, t=topic: got.__setitem__(t, got[t] + 1), SENSOR_QOS)
    diags = []
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, RELIABLE_QOS)
    # Scheduled as the stack runs it: its pace is what is measured, not how much CPU a busy machine leaves it.
    bridge = stack.start("go1_sim_bridge", "sim_bridge_node", log=tmp_path / "sim.log", realtime=True)
    assert stack.spin_until(lambda: len(low) > 10 and joints, 20.0), (tmp_path / "sim.log").read_text()
    low.clear()
    joints.clear()
    for k in got:
        got[k] = 0
    stack.spin_for(2.5)
    stamps = [t for t, _ in low]
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    print(f"/low_state: {len(stamps)} messages in {stamps[-1] - stamps[0]:.2f} s = {rate:.1f} Hz; "
          f"/joint_states {len(joints)}, {got}")
    # One message per physics step: the bridge's own stamps 4 ms apart (the median: a busy machine delays some,
    # and the rate as a figure is runtime_bench's).
    header = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in low])
    assert float(np.median(np.diff(header))) == pytest.approx(spec.PHYSICS_DT, abs=1e-3)
    assert got["/odom"] > 0.8 * len(stamps)  # every physics step
    # The tools' topics at state_topics_rate (50 Hz of 250): a fifth of the steps, give or take a busy machine.
    assert 0.1 * len(stamps) < len(joints) < 0.3 * len(stamps)
    assert 0.1 * len(stamps) < min(got["/imu/data"], got["/foot_contacts"]) < 0.3 * len(stamps)
    # The same state on both: a /joint_states message equals the /low_state of its stamp.
    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m for _, m in low}
    pairs = [(j, by_stamp[(j.header.stamp.sec, j.header.stamp.nanosec)]) for j in joints
             if (j.header.stamp.sec, j.header.stamp.nanosec) in by_stamp]
    assert pairs
    j, s = pairs[-1]
    assert tuple(j.name) == spec.JOINT_NAMES
    np.testing.assert_array_equal(j.position, s.position)
    np.testing.assert_array_equal(j.effort, s.effort)
    assert s.imu_valid and s.feet_valid and abs(np.linalg.norm(s.orientation) - 1.0) < 1e-6
    def physics_clock() -> list[tuple[float, float]]:
        """(the bridge's wall-clock stamp, its simulated time) of each /diagnostics, the first left out (start-up)."""
        return [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                 float(next(kv.value for kv in st.values if kv.key == "sim_time")))
                for m in diags for st in m.status if st.name == "sim_bridge: physics"][1:]

    assert stack.spin_until(lambda: len(physics_clock()) >= 3, 6.0)
    status = _diagnostics(diags)["sim_bridge: physics"]
    print(f"sim bridge diagnostics: {status}")
    assert status["damping"] == "true"
    # Real time over two seconds or more of the bridge's own clocks, not its last 1 s sample: one 100 ms stall of
    # a loaded machine costs that sample 0.1 and this figure under 0.05 (runtime_bench measures 0.999 or more).
    (t0, sim0), (t1, sim1) = physics_clock()[0], physics_clock()[-1]
    rtf = (sim1 - sim0) / (t1 - t0)
    print(f"real-time factor {rtf:.3f} over {t1 - t0:.1f} s (the bridge's last sample {status['rtf']})")
    assert t1 - t0 >= 1.9 and rtf > 0.9
    assert stack.stop(bridge) == 0


def test_stale_commands_fall_to_damping_within_100_ms(stack, tmp_path):
    """Feed-forward 1 N m on every joint (kp = kd = 0), then silence: the effort must leave 1.0 in time."""
    states = []
    stack.node.create_subscription(LowState, "/low_state", lambda m: states.append((time.monotonic(), m)), SENSOR_QOS)
    diags = []
    stack.node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, RELIABLE_QOS)
    pub = stack.node.create_publisher(JointCommand, "/joint_commands", SENSOR_QOS)
    bridge = stack.start("go1_sim_bridge", "sim_bridge_node", log=tmp_path / "sim.log")
    assert stack.spin_until(lambda: states and pub.get_subscription_count() > 0, 20.0)
    cmd = JointCommand()
    cmd.tau = np.ones(spec.NUM_JOINTS)
    following = lambda m: np.allclose(m.effort, 1.0)  # noqa: E731
    for _ in range(25):  # 0.5 s at 50 Hz
        pub.publish(cmd)
        last_sent = time.monotonic()
        stack.spin_for(0.02)
    assert following(states[-1][1]), "the bridge did not follow the command"
    states.clear()
    assert stack.spin_until(lambda: any(not following(m) for _, m in states), 1.0)
    damped_at = next(t for t, m in states if not following(m))
    latency = damped_at - last_sent
    print(f"last command -> damping seen on /low_state: {1000 * latency:.1f} ms (command_timeout 100 ms)")
    assert latency < 0.1 + 0.1  # damping within 100 ms of the command going stale
    # Then down the stop ladder (hold, crouch, lie down) into damping, bounded in time.
    diags.clear()
    ladder = LadderConfig()
    assert stack.spin_until(lambda: diags and _diagnostics(diags)["sim_bridge: physics"]["damping"] == "true",
                            0.1 + ladder.to_damping() + 2.0)  # + a 1 Hz diagnostics period, + slack
    assert stack.stop(bridge) == 0
    assert "lying down done: damping" in (tmp_path / "sim.log").read_text()


# --- fault manager ---------------------------------------------------------------------------------------------
def test_fault_manager_rejects_bad_requests_and_changes_nothing(stack, tmp_path):
    faults = []
    stack.node.create_subscription(FaultState, "/faults", faults.append, FAULTS_QOS)
    client = stack.node.create_client(InjectFault, "/inject_fault")
    manager = stack.start("impaired_loco_controller", "fault_manager", log=tmp_path / "fm.log")
    assert stack.spin_until(lambda: faults and client.service_is_ready(), 20.0)

    def call(**fields) -> InjectFault.Response:
        future = client.call_async(InjectFault.Request(**fields))
        assert stack.spin_until(future.done, 5.0)
        return future.result()

    bad = [
        (dict(joint="FL_knee", mode="zero_torque"), "valid joints: FR_hip, FR_thigh, FR_calf"),
        (dict(joint="FL_calf", mode="broken"), "valid modes: zero_torque, locked, clear"),
        (dict(joint="FL_calf", mode="locked", lock_position=0.0), "outside FL_calf's range [-2.818, -0.888]"),
        (dict(joint="FL_calf", mode="locked", lock_position=math.nan), "no joint state"),
        (dict(joint="all", mode="locked", lock_position=-1.0), "only valid with mode 'clear'"),
        (dict(joint="FL_calf", mode="zero_torque", duration=-1.0), "duration"),
    ]
    for request, expected in bad:
        response = call(**request)
        assert not response.success and expected in response.message, (request, response.message)
        assert not any(response.active_faults.mode)
    faults.clear()
    stack.spin_for(1.2)  # periodic /faults at 2 Hz: still nothing in force
    assert len(faults) >= 2 and not any(any(m.mode) for m in faults)

    response = call(joint="FL_calf", mode="locked", lock_position=-1.5, duration=0.5)
    assert response.success, response.message
    idx = spec.resolve_joint("FL_calf").index
    assert response.active_faults.mode[idx] == FaultState.LOCKED and response.active_faults.lock_position[idx] == -1.5
    assert stack.spin_until(lambda: faults[-1].mode[idx] == FaultState.LOCKED, 2.0)
    assert stack.spin_until(lambda: not any(faults[-1].mode), 2.0)  # the 0.5 s fault expired
    assert stack.stop(manager) == 0


def test_faults_hold_their_meaning_without_the_fault_manager(stack, tmp_path):
    """A timed fault ends on the bridge even with its fault manager killed; a restarted fault manager starts
    with no faults, and the bridge takes that clear and says so (docs/runtime_sim.md, "Fault manager restart")."""
    diags = []
    stack.node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, RELIABLE_QOS)
    client = stack.node.create_client(InjectFault, "/inject_fault")
    stack.start("go1_sim_bridge", "sim_bridge_node", log=tmp_path / "sim.log")
    manager = stack.start("impaired_loco_controller", "fault_manager", log=tmp_path / "fm.log")
    assert stack.spin_until(client.service_is_ready, 20.0)

    def sim_faults() -> str | None:
        status = _diagnostics(diags[-1:]).get("sim_bridge: physics") if diags else None
        return status["active_faults"] if status else None

    def inject(**fields) -> None:
        # Right after a SIGKILL the dead server is still in discovery and a request can go to it unanswered:
        # ask again until the live one answers.
        for _ in range(6):
            future = client.call_async(InjectFault.Request(**fields))
            if stack.spin_until(future.done, 5.0):
                assert future.result().success, future.result().message
                return
            client.remove_pending_request(future)
        pytest.fail("no answer from /inject_fault")

    assert stack.spin_until(lambda: sim_faults() == "none", 20.0)  # the bridge is up and reporting
    inject(joint="FL_calf", mode="zero_torque", duration=5.0)
    assert stack.spin_until(lambda: sim_faults() == "FL_calf zero_torque", 4.0)
    manager.kill()  # SIGKILL: nothing left to clear the fault when its 5 s are up
    manager.wait()
    assert stack.spin_until(lambda: sim_faults() == "none", 15.0), (tmp_path / "sim.log").read_text()
    assert "fault duration over" in (tmp_path / "sim.log").read_text()

    manager = stack.start("impaired_loco_controller", "fault_manager", log=tmp_path / "fm2.log")
    assert stack.spin_until(lambda: "serving /inject_fault" in (tmp_path / "fm2.log").read_text(), 20.0)
    inject(joint="RR_hip", mode="zero_torque")  # until cleared
    assert stack.spin_until(lambda: sim_faults() == "RR_hip zero_torque", 10.0)
    manager.kill()
    manager.wait()
    stack.start("impaired_loco_controller", "fault_manager", log=tmp_path / "fm3.log")
    assert stack.spin_until(lambda: sim_faults() == "none", 20.0), (tmp_path / "sim.log").read_text()
    assert "faults in force: none (were: RR_hip zero_torque; set by /faults)" in (tmp_path / "sim.log").read_text()
    # The bridge can take the clear before the new manager's log line reaches its file: wait for the line.
    assert stack.spin_until(lambda: "earlier fault_manager" in (tmp_path / "fm3.log").read_text(), 10.0), \
        (tmp_path / "fm3.log").read_text()


# --- recorder and report ---------------------------------------------------------------------------------------
def test_recorder_writes_a_complete_bag_and_the_report_reads_it(stack, tmp_path):
    bag = tmp_path / "trial"
    recorder = stack.start(
        "impaired_loco_recording", "trial_recorder", "-p", f"output_dir:={bag}", log=tmp_path / "rec.log"
    )
    node = stack.node
    pubs = {
        "/joint_states": node.create_publisher(JointState, "/joint_states", SENSOR_QOS),
        "/imu/data": node.create_publisher(Imu, "/imu/data", SENSOR_QOS),
        "/foot_contacts": node.create_publisher(FootContacts, "/foot_contacts", SENSOR_QOS),
        "/odom": node.create_publisher(Odometry, "/odom", SENSOR_QOS),
        "/low_state": node.create_publisher(LowState, "/low_state", SENSOR_QOS),
        "/cmd_vel": node.create_publisher(Twist, "/cmd_vel", RELIABLE_QOS),
        "/joint_commands": node.create_publisher(JointCommand, "/joint_commands", SENSOR_QOS),
        "/faults": node.create_publisher(FaultState, "/faults", FAULTS_QOS),
        "/joint_status": node.create_publisher(JointStatusEstimate, "/joint_status", RELIABLE_QOS),
        "/diagnostics": node.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE_QOS),
    }
    assert stack.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 20.0), (
        (tmp_path / "rec.log").read_text())
    stack.spin_for(0.5)  # let every subscription finish matching

    # A trial at nominal rates: state 250 Hz, commands and estimates 50 Hz, /cmd_vel 10 Hz, /faults 2 Hz,
    # /diagnostics 1 Hz. Walking at 0.5 m/s as commanded; 1 s into the report's steady state (SETTLE_S after the
    # first command) FL_calf goes limp and for 2 s the robot makes 0.3 m/s;
    # the estimator names FL_calf from then on.
    idx = spec.resolve_joint("FL_calf").index
    sent = {topic: 0 for topic in pubs}
    start = time.monotonic()
    onset = None
    x = 0.0
    fault_at = SETTLE_S + 1.0  # s
    steps = round((fault_at + 2.0) / spec.PHYSICS_DT)
    for k in range(steps):
        t = k * spec.PHYSICS_DT
        time.sleep(max(0.0, start + t - time.monotonic()))
        faulty = t >= fault_at
        if faulty and onset is None:
            onset = node.get_clock().now().to_msg()
        vx = 0.3 if faulty else 0.5
        odom = Odometry()
        odom.pose.pose.position.x, odom.pose.pose.position.z = x, 0.28
        odom.pose.pose.orientation.w = 1.0
        odom.twist.twist.linear.x = vx
        x += vx * spec.PHYSICS_DT
        for topic, msg in (("/joint_states", JointState(name=list(spec.JOINT_NAMES), position=[t] * 12)),
                           ("/imu/data", Imu()), ("/foot_contacts", FootContacts()), ("/odom", odom),
                           ("/low_state", LowState())):
            pubs[topic].publish(msg)
            sent[topic] += 1
        if k % 5 == 0:
            pubs["/joint_commands"].publish(JointCommand())
            status = JointStatusEstimate(status=idx + 1 if faulty else 0, impaired_joint="FL_calf" if faulty else "")
            pubs["/joint_status"].publish(status)
            sent["/joint_commands"] += 1
            sent["/joint_status"] += 1
        if k % 25 == 0:
            cmd = Twist()
            cmd.linear.x = 0.5
            pubs["/cmd_vel"].publish(cmd)
            sent["/cmd_vel"] += 1
        if k % 125 == 0:
            state = FaultState()
            if faulty:
                state.mode[idx] = FaultState.ZERO_TORQUE
                state.onset[idx] = onset
            pubs["/faults"].publish(state)
            sent["/faults"] += 1
        if k % 250 == 0:
            pubs["/diagnostics"].publish(DiagnosticArray(status=[DiagnosticStatus(name="test")]))
            sent["/diagnostics"] += 1
        stack.executor.spin_once(timeout_sec=0)
    stack.spin_for(0.5)  # let the last messages arrive
    assert stack.stop(recorder) == 0
    log = (tmp_path / "rec.log").read_text()
    assert "bag closed" in log, log

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    with Reader(bag) as reader:
        states = [deserialize_message(raw, JointState) for c, _, raw in reader.messages() if c.topic == "/joint_states"]
        diagnostics = [deserialize_message(raw, DiagnosticArray) for c, _, raw in reader.messages()
                       if c.topic == "/diagnostics"]
    # The recorder's own bag state is on /diagnostics too (recorded with the trial's): every other message is
    # this test's, each one once.
    own = sum(1 for m in diagnostics if [s.name for s in m.status] == ["trial_recorder: bag"])
    assert counts["/diagnostics"] - own == sent["/diagnostics"], [m.status for m in diagnostics]
    counts["/diagnostics"] -= own
    assert {k: v for k, v in counts.items() if v} == sent, log  # topics this test did not publish: 0 messages
    assert [m.position[0] for m in states] == pytest.approx([k * spec.PHYSICS_DT for k in range(steps)])
    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as f:
        decoded = sum(1 for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert decoded == sum(sent.values()) + own

    out = tmp_path / "report.json"
    result = subprocess.run(
        [sys.executable, "-m", "impaired_loco_recording.trial_report", str(bag), "--json", str(out)],
        capture_output=True, text=True, timeout=60,
    )
    assert result.returncode == 0, result.stderr
    print(result.stdout)
    summary = json.loads(out.read_text())
    (fault,) = summary["faults"]
    assert fault["joint"] == "FL_calf" and fault["mode"] == "zero_torque"
    # Receive times scatter the boundary by a few samples of 0.2 m/s error at most.
    assert fault["rmse_vx_before"] == pytest.approx(0.0, abs=0.03)
    assert fault["rmse_vx_after"] == pytest.approx(0.2, abs=0.03)
    assert fault["diagnosis"] == "FL_calf" and fault["diagnosis_correct"]
    assert summary["falls"] == 0
    assert summary["distance_m"] == pytest.approx(0.5 * fault_at + 0.3 * 2.0, abs=0.01)
    assert Path(summary["plot"]).stat().st_size > 10_000


def test_recorder_closes_the_bag_on_sigterm(stack, tmp_path):
    bag = tmp_path / "trial"
    recorder = stack.start(
        "impaired_loco_recording", "trial_recorder", "-p", f"output_dir:={bag}", log=tmp_path / "rec.log"
    )
    pub = stack.node.create_publisher(Twist, "/cmd_vel", RELIABLE_QOS)
    assert stack.spin_until(lambda: pub.get_subscription_count() > 0, 20.0)
    for _ in range(10):
        pub.publish(Twist())
        stack.spin_for(0.02)
    stack.spin_for(0.3)
    recorder.send_signal(signal.SIGTERM)
    assert recorder.wait(10) == 0
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    with Reader(bag) as reader:
        diagnostics = [deserialize_message(raw, DiagnosticArray) for c, _, raw in reader.messages()
                       if c.topic == "/diagnostics"]
    # Beside the 10 /cmd_vel only the recorder's own bag state on /diagnostics (none if it closed before its first).
    assert all([s.name for s in m.status] == ["trial_recorder: bag"] for m in diagnostics), diagnostics
    assert counts.pop("/cmd_vel") == 10 and counts.pop("/diagnostics") == len(diagnostics), counts
    assert not any(counts.values()) and meta["message_count"] == 10 + len(diagnostics), counts
    assert "/cmd_vel 10" in (tmp_path / "rec.log").read_text()


def test_a_sigkilled_recorder_leaves_a_bag_that_trial_reindex_makes_whole(stack, tmp_path):
    """SIGKILL while recording a steady stream: the bag cannot be opened as it is; trial_reindex rebuilds it and it
    holds the trial up to at most about a second before the kill (flush_period 0.5 s)."""
    bag = tmp_path / "trial"
    recorder = stack.start(
        "impaired_loco_recording", "trial_recorder", "-p", f"output_dir:={bag}", log=tmp_path / "rec.log"
    )
    pub = stack.node.create_publisher(JointState, "/joint_states", SENSOR_QOS)
    assert stack.spin_until(lambda: pub.get_subscription_count() > 0, 20.0)
    stack.spin_for(0.5)
    start = time.monotonic()
    k = 0
    while time.monotonic() - start < 3.0:
        pub.publish(JointState(name=list(spec.JOINT_NAMES), position=[time.monotonic() - start] * 12))
        k += 1
        stack.spin_for(spec.PHYSICS_DT)
    killed_at = time.monotonic() - start
    recorder.kill()
    recorder.wait()
    assert not (bag / "metadata.yaml").exists()
    report = subprocess.run([executable("impaired_loco_recording", "trial_report"), str(bag)],
                            capture_output=True, text=True, timeout=60)
    assert report.returncode == 1 and f"trial_reindex {bag}" in report.stderr, report.stderr
    result = subprocess.run([executable("impaired_loco_recording", "trial_reindex"), str(bag)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    print(result.stdout)
    with Reader(bag) as reader:
        last = max(deserialize_message(raw, JointState).position[0] for c, _, raw in reader.messages()
                   if c.topic == "/joint_states")
    lost = killed_at - last
    print(f"SIGKILL after {killed_at:.2f} s of {k} messages: the rebuilt bag ends {lost:.2f} s before the kill")
    # flush_period 0.5 s plus a busy machine's delays in the recorder's executor and timer.
    assert lost < 1.5
