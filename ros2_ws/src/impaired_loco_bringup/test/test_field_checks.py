"""Every project process publishes with ROS_PYTHON_CHECK_FIELDS=1: a wrong-length array is refused at publish.

Jazzy's rclpy skips the size check of fixed-size arrays unless the variable is set; then an 11-entry list in a
float64[12] field goes out with a 12th value read from past the list. The check runs in a child process with
the environment the project's launcher gives its children (processes.isolated_env), as every node gets it.
"""

from __future__ import annotations

import subprocess
import sys

from impaired_loco_bringup.processes import isolated_env

CHILD = """
import rclpy
from impaired_loco_interfaces.msg import JointCommand
rclpy.init()
node = rclpy.create_node("field_check")
pub = node.create_publisher(JointCommand, "/joint_commands", 1)
msg = JointCommand()
try:  # with the check on, the message's setter already refuses it; publish never sends it
    msg.q = [0.0] * 11
    pub.publish(msg)
except Exception as err:
    print("refused:", type(err).__name__, err)
else:
    print("published")
node.destroy_node()
rclpy.shutdown()
"""


def test_launcher_environment_turns_field_checks_on():
    assert isolated_env()["ROS_PYTHON_CHECK_FIELDS"] == "1"


def test_a_wrong_length_array_is_refused_at_publish():
    out = subprocess.run([sys.executable, "-c", CHILD], env=isolated_env(), capture_output=True, text=True,
                         timeout=120)
    assert "refused:" in out.stdout, out.stdout + out.stderr
