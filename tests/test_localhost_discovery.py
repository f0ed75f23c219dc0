"""The nodes the project's launcher starts discover on this host over UDP alone, and still talk to a node that
runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (a user's teleop or `ros2 topic echo`).

Fast DDS's shared-memory transport, which rmw_fastrtps always adds for LOCALHOST, stalled a node's sends for
about 0.33 s when another node joined (docs/runtime_sim.md, "A node joining the graph"). Fast DDS names the
threads of each transport (`dds.shm.<port>`, `dds.udp.<port>`): the node started with processes.isolated_env
must have no shared-memory thread, and a LOCALHOST node must receive what it publishes.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from impaired_loco_controller.processes import isolated_env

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


def test_launched_nodes_use_no_shared_memory_and_reach_a_localhost_node():
    stack = isolated_env()
    user = {k: v for k, v in stack.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    user["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER], env=user, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    pub = subprocess.run([sys.executable, "-c", PUBLISHER], env=stack, capture_output=True, text=True, timeout=120)
    sub_out, _ = sub.communicate(timeout=120)
    threads = next(line for line in pub.stdout.splitlines() if line.startswith("threads:")).split()[1:]
    assert "dds.udp" in threads and "dds.shm" not in threads, pub.stdout + pub.stderr
    assert int(sub_out.split("received:")[1].split()[0]) >= 10, sub_out
