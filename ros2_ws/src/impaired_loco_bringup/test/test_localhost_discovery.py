"""The nodes the project's launcher starts discover on this host over UDP alone, and still talk to a node that
runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (a user's teleop or `ros2 topic echo`).

Fast DDS's shared-memory transport, which rmw_fastrtps always adds for LOCALHOST, stalled a node's sends for
about 0.33 s when another node joined (docs/runtime_sim.md, "A node joining the graph"). Fast DDS names the
threads of each transport (`dds.shm.<port>`, `dds.udp.<port>`): the node started with processes.isolated_env
must have no shared-memory thread, and a LOCALHOST node must receive what it publishes. The same holds for a
node started as docker/compose.yaml starts every container: its environment, through the image's entrypoint.
"""

from __future__ import annotations

import os
import random
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from impaired_loco_bringup.processes import isolated_env

ROOT = Path(__file__).resolve().parents[4]  # the repository

pytestmark = pytest.mark.integration

PUBLISHER = """
import glob, time
import rclpy
from std_msgs.msg import Int32
rclpy.init()
node = rclpy.create_node("discovery_publisher")
pub = node.create_publisher(Int32, "/discovery_check", 10)
deadline = time.monotonic() + 60.0
while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
    time.sleep(0.05)
for k in range(50):
    pub.publish(Int32(data=k))
    time.sleep(0.02)
threads = sorted({open(t + "/comm").read().strip().rsplit(".", 1)[0] for t in glob.glob("/proc/self/task/*")})
print("threads:", " ".join(threads), flush=True)
time.sleep(1.0)
node.destroy_node()
rclpy.try_shutdown()
"""

SUBSCRIBER = """
import time
import rclpy
from std_msgs.msg import Int32
rclpy.init()
node = rclpy.create_node("discovery_subscriber")
got = []
node.create_subscription(Int32, "/discovery_check", got.append, 10)
deadline = time.monotonic() + 60.0
while len(got) < 10 and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
print("received:", len(got), flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""


def check_no_shared_memory_and_a_localhost_node_receives(stack: dict[str, str], publisher: list[str],
                                                         cwd: Path | None = None) -> None:
    user = {k: v for k, v in stack.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    user["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER], env=user, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    pub = subprocess.run([*publisher, "-c", PUBLISHER], env=stack, cwd=cwd, capture_output=True, text=True,
                         timeout=120)
    sub_out, _ = sub.communicate(timeout=120)
    threads = next(line for line in pub.stdout.splitlines() if line.startswith("threads:")).split()[1:]
    assert "dds.udp" in threads and "dds.shm" not in threads, pub.stdout + pub.stderr
    assert int(sub_out.split("received:")[1].split()[0]) >= 10, sub_out


def test_launched_nodes_use_no_shared_memory_and_reach_a_localhost_node():
    check_no_shared_memory_and_a_localhost_node_receives(isolated_env(), [sys.executable])


def compose_environment(service: str, shell: dict[str, str]) -> dict[str, str]:
    """A service's `environment:` from docker/compose.yaml, filled in from the shell's variables as compose does
    (${VAR:-default}, ${VAR-default}), with the image's /opt/impaired_loco being this repository."""
    def fill(m: re.Match) -> str:
        if m[2] == ":-":
            return shell.get(m[1]) or (m[3] or "")
        return shell[m[1]] if m[1] in shell else (m[3] or "")

    raw = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())["services"][service]["environment"]
    env = {k: re.sub(r"\$\{(\w+)(?:(:?-)([^}]*))?\}", fill, str(v)) for k, v in raw.items()}
    return {k: v.replace("/opt/impaired_loco/", f"{ROOT}/") for k, v in env.items()}


def test_a_container_of_compose_uses_no_shared_memory_even_with_localhost_in_the_shell():
    """compose's environment (what a shell with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST exported gives it) and the
    image's entrypoint, in front of a node, as in every container."""
    base = {k: v for k, v in os.environ.items() if not k.startswith(("ROS_", "FASTRTPS_"))}
    shell = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": str(random.randint(1, 100))}
    stack = dict(base, **compose_environment("policy", shell), ROS_SETUP="/dev/null",
                 WORKSPACE_SETUP=str(ROOT / "ros2_ws" / "install" / "setup.bash"))
    check_no_shared_memory_and_a_localhost_node_receives(
        stack, [str(ROOT / "docker" / "entrypoint.sh"), sys.executable], cwd=ROOT)


def test_a_node_started_from_a_localhost_shell_uses_no_shared_memory(tmp_path):
    """However a node of the stack is started (the CLI's bringup and `ros2 launch` pass the shell's environment
    on), LOCALHOST becomes the UDP-only profile in the node itself (impaired_loco_ros.node_main.run_node)."""
    from impaired_loco_bringup.processes import NodeSpec, ProcessGroup

    shell = {k: v for k, v in isolated_env().items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    shell["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with ProcessGroup(env=shell, log_dir=tmp_path) as group:
        node = group.start(NodeSpec("impaired_loco_controller", "fault_manager", "fault_manager.yaml"))
        deadline = time.monotonic() + 60.0
        while "serving /inject_fault" not in (tmp_path / "fault_manager.log").read_text():
            assert node.process.poll() is None and time.monotonic() < deadline, \
                (tmp_path / "fault_manager.log").read_text()
            time.sleep(0.2)
        tasks = Path(f"/proc/{node.process.pid}/task")
        threads = {(t / "comm").read_text().strip().rsplit(".", 1)[0] for t in tasks.iterdir()}
    assert "dds.udp" in threads and "dds.shm" not in threads, sorted(threads)
