"""`docker compose down` stops cleanly: SIGTERM to the command the container runs closes the bag and makes the
hardware bridge send damping.

The commands are docker/compose.yaml's own (`hw_bridge`, `recorder`), run by docker/entrypoint.sh as the image's
entrypoint runs them after tini, which forwards SIGTERM to its child. The entrypoint execs the command, so the
process the test signals is the node itself, as tini's child is in the container. Only the environment differs:
the pip world's setup files instead of /opt/ros/jazzy, compose's variables pointing the bridge at a fake Go1 on
loopback with normal scheduling on any CPU, and a working directory laid out as the image's (/opt/impaired_loco).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from hw_bridge_rig import FakeGo1, Probe, is_damping, random_domain, ros_env, stand_up

REPO_ROOT = Path(__file__).resolve().parents[4]
ENTRYPOINT = REPO_ROOT / "docker" / "entrypoint.sh"

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def compose_command(service: str, variables: dict[str, str]) -> list[str]:
    """The service's command from compose.yaml, with compose's ${VAR:-default} filled in from `variables`."""
    command = yaml.safe_load((REPO_ROOT / "docker" / "compose.yaml").read_text())["services"][service]["command"]
    return [re.sub(r"\$\{(\w+)(?::-([^}]*))?\}", lambda m: variables.get(m[1]) or (m[2] or ""), str(a))
            for a in command]


def start(service: str, variables: dict[str, str], domain: int, workdir: Path, log: Path) -> subprocess.Popen:
    env = ros_env(domain)
    env.update(ROS_SETUP="/dev/null", WORKSPACE_SETUP=str(REPO_ROOT / "ros2_ws" / "install" / "setup.bash"))
    with log.open("w") as out:
        return subprocess.Popen([str(ENTRYPOINT), *compose_command(service, variables)], cwd=workdir, env=env,
                                stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)  # a group to clean up, whatever the entrypoint did


def test_sigterm_closes_the_bag_and_the_bridge_damps(udp_ports, tmp_path):
    robot_port, local_port = udp_ports
    domain = random_domain()
    workdir = tmp_path / "opt_impaired_loco"  # the image's working directory: the workspace, and bags/ for output
    workdir.mkdir()
    (workdir / "ros2_ws").symlink_to(REPO_ROOT / "ros2_ws")
    variables = {"GO1_IP": "127.0.0.1", "GO1_PORT": str(robot_port), "LOCAL_PORT": str(local_port),
                 "BRIDGE_RT_PRIORITY": "0", "BRIDGE_CPU": "-1"}
    fake = FakeGo1(robot_port)
    fake.start()
    probe = Probe(domain)
    procs: dict[str, subprocess.Popen] = {}
    try:
        procs["hw_bridge"] = start("hw_bridge", variables, domain, workdir, tmp_path / "hw_bridge.log")
        procs["recorder"] = start("recorder", variables, domain, workdir, tmp_path / "recorder.log")
        fake.wait_for_commands(timeout=60)
        # Out of damping first, so that the damping after SIGTERM is the shutdown's.
        stand_up(probe, timeout=20.0, attempts=3)
        time.sleep(0.5)  # the recorder has /joint_states to write

        for name in ("recorder", "hw_bridge"):
            t_signal = time.monotonic()
            procs[name].send_signal(signal.SIGTERM)
            assert procs[name].wait(30) == 0, (tmp_path / f"{name}.log").read_text()[-3000:]
            if name == "hw_bridge":
                fake.wait_until(t_signal)
                before = [c for t, c in fake.commands if t < t_signal]
                assert before and not is_damping(before[-1]), "the bridge was already damping when SIGTERM came"
                assert is_damping(fake.since(t_signal)[-1][1]), "the bridge's last command after SIGTERM"
    finally:
        for proc in procs.values():
            try:
                os.killpg(proc.pid, signal.SIGKILL)  # the node, or anything a broken entrypoint left behind
            except ProcessLookupError:
                pass
            proc.wait()
        probe.close()
        fake.close()

    (bag,) = (workdir / "bags").iterdir()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] > 0
    topics = {t["topic_metadata"]["name"] for t in meta["topics_with_message_count"]}
    assert "/joint_states" in topics
    for name in procs:
        assert "Traceback" not in (tmp_path / f"{name}.log").read_text(), name
