"""The launch files and nodes run by the real ROS 2 command line, as on a full ROS 2 install: `ros2 launch` of the
demo (its timeline walks, injects a fault and ends the launch; the bag is closed) and of bringup (walk, a
`ros2 topic pub` command, a `ros2 service call` fault, Ctrl-C; the bag is closed), `ros2 run` of a node and
`ros2 service call` of its service.

The command line comes from ../shared/ros2cli (the sources of launch, launch_ros and ros2cli, which the package
registry does not have), installed on first use into ros2_ws/build/ros2cli; skipped where that folder is absent.
The nodes get the launcher's isolation (processes.isolated_env: a private domain, this host, UDP alone).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

pytestmark = [pytest.mark.integration, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[4]  # the repository
WALK_TIMEOUT = 90.0  # s from `ros2 launch` to walking on a loaded 2-core machine
POLICY_STATUS = "policy_node: control loop"  # the policy node's DiagnosticStatus name


class Ros2Process:
    """A `ros2 ...` process in a session of its own, as a terminal runs it: Ctrl-C goes to its whole group."""

    def __init__(self, env: dict[str, str], args: list[str], log: Path) -> None:
        self.log = log
        with log.open("w") as out:
            self.proc = subprocess.Popen(["ros2", *args], env=env, cwd=REPO, stdout=out, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, start_new_session=True)

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def ctrl_c(self, timeout: float = 60.0) -> int:
        os.killpg(self.proc.pid, signal.SIGINT)
        return self.proc.wait(timeout)

    def kill(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)  # whatever a failed test left running
        except ProcessLookupError:
            pass
        self.proc.wait()


def ros2(env: dict[str, str], *args: str, timeout: float = 60.0) -> str:
    """A short `ros2` command; its output (it must succeed)."""
    done = subprocess.run(["ros2", *args], env=env, cwd=REPO, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"ros2 {' '.join(args)}: {done.stdout}{done.stderr}"
    return done.stdout


def service_call(env: dict[str, str], name: str, srv: str, request: str, attempts: int = 3) -> str:
    """`ros2 service call`: waits for the service itself; again on a timeout (a server still being discovered)."""
    for _ in range(attempts):
        out = ros2(env, "service", "call", name, srv, request, timeout=90.0)
        if "response:" in out:
            return out
    pytest.fail(f"no response from {name}: {out}")


def bag_topics(bag: Path) -> dict[str, int]:
    """Topic -> message count of a closed bag (its metadata.yaml is written when the recorder closes it)."""
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}


def wait_for_walk(env: dict[str, str], launch: Ros2Process) -> None:
    """Until the policy node's /diagnostics say `walk`, read with `ros2 topic echo`."""
    deadline = time.monotonic() + WALK_TIMEOUT
    while time.monotonic() < deadline:
        assert launch.proc.poll() is None, launch.text()[-4000:]
        # The policy node's array only: five nodes publish /diagnostics, and the first array of any of them (one
        # echo every few seconds on a loaded machine) missed the policy node's walk for 90 s in one run.
        done = subprocess.run(["ros2", "topic", "echo", "--once", "--timeout", "20", "--field", "status",
                               "--filter", f"any(s.name == '{POLICY_STATUS}' for s in m)", "/diagnostics",
                               "diagnostic_msgs/msg/DiagnosticArray"], env=env, cwd=REPO, capture_output=True,
                              text=True, timeout=60)
        if "key='state', value='walk'" in done.stdout:
            return
        assert "key='state', value='damping'" not in done.stdout, done.stdout + launch.text()[-4000:]
    pytest.fail(f"not walking after {WALK_TIMEOUT:.0f} s:\n{launch.text()[-4000:]}")


def test_ros2_launch_bringup_walks_takes_a_fault_and_closes_its_bag_on_ctrl_c(ros2_env, tmp_path):
    bag = tmp_path / "bag"
    launch = Ros2Process(ros2_env, ["launch", "impaired_loco_bringup", "bringup.launch.py", "autostart:=true",
                                    f"output_dir:={bag}"], tmp_path / "launch.log")
    try:
        wait_for_walk(ros2_env, launch)
        ros2(ros2_env, "topic", "pub", "--times", "10", "--rate", "10", "/cmd_vel", "geometry_msgs/msg/Twist",
             "{linear: {x: 0.5}}")
        out = service_call(ros2_env, "/inject_fault", "impaired_loco_interfaces/srv/InjectFault",
                           "{joint: FL_calf, mode: zero_torque}")
        assert "success=True" in out, out
        time.sleep(1.0)  # the fault in the bag
        assert launch.ctrl_c() == 0, launch.text()[-4000:]
    finally:
        launch.kill()
    log = launch.text()
    assert "Traceback" not in log, log[-4000:]
    topics = bag_topics(bag)
    assert topics["/cmd_vel"] >= 5 and topics["/faults"] > 0 and topics["/joint_states"] > 0, topics


def test_ros2_launch_demo_runs_its_timeline_and_ends_with_the_bag_closed(ros2_env, tmp_path):
    """The timeline needs no operator: it waits for the walk, commands 1 m/s, injects FL_calf zero torque after
    5 s and ends the launch, which stops every node (exit 0)."""
    bag = tmp_path / "demo"
    launch = Ros2Process(ros2_env, ["launch", "impaired_loco_bringup", "demo.launch.py", "duration:=7.0",
                                    f"output_dir:={bag}"], tmp_path / "demo.log")
    try:
        assert launch.proc.wait(WALK_TIMEOUT + 60.0) == 0, launch.text()[-4000:]
    finally:
        launch.kill()
    log = launch.text()
    assert "demo: walking" in log and "inject FL_calf zero_torque" in log and "Traceback" not in log, log[-4000:]
    topics = bag_topics(bag)
    assert topics["/cmd_vel"] > 0 and topics["/faults"] > 0 and topics["/odom"] > 0, topics
    report = ros2(ros2_env, "run", "impaired_loco_recording", "trial_report", str(bag), timeout=120.0)
    assert "FL_calf" in report, report


def test_ros2_run_a_node_and_call_its_service(ros2_env, tmp_path):
    node = Ros2Process(ros2_env, ["run", "impaired_loco_controller", "fault_manager"], tmp_path / "fm.log")
    try:
        refused = service_call(ros2_env, "/inject_fault", "impaired_loco_interfaces/srv/InjectFault",
                               "{joint: FL_knee, mode: zero_torque}")
        assert "success=False" in refused and "valid joints" in refused, refused
        done = service_call(ros2_env, "/inject_fault", "impaired_loco_interfaces/srv/InjectFault",
                            "{joint: RR_hip, mode: zero_torque, duration: 0.5}")
        assert "success=True" in done, done
        assert "/fault_manager" in ros2(ros2_env, "node", "list").split()
        # `ros2 run` does not forward SIGINT: the terminal's Ctrl-C reaches the node through the group.
        node.ctrl_c(timeout=30.0)
    finally:
        node.kill()
    assert "Traceback" not in node.text(), node.text()
