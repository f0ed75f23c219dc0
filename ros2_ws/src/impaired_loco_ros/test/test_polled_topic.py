"""impaired_loco_ros.polled_topic: a burst of messages costs its owner one callback per poll, the newest."""

from __future__ import annotations

import os
import random
import time

import pytest
import rclpy
from geometry_msgs.msg import Twist
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from impaired_loco_ros.polled_topic import PolledTopic

pytestmark = pytest.mark.integration
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)
BURST = 500


def test_a_burst_is_taken_one_message_per_poll_and_the_last_is_the_newest():
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=random.randint(1, 200))
    owner = rclpy.create_node("owner", context=context)
    sender = rclpy.create_node("sender", context=context)
    taken: list[float] = []
    polled = PolledTopic(owner, "cmd_vel", Twist, "/cmd_vel", lambda m: taken.append(m.linear.x), QOS)
    try:
        pub = sender.create_publisher(Twist, "/cmd_vel", QOS)
        deadline = time.monotonic() + 20.0
        while pub.get_subscription_count() == 0:  # discovery
            assert time.monotonic() < deadline, "the polled subscription was never matched"
            time.sleep(0.05)
        assert "owner_cmd_vel" in owner.get_node_names()
        msg = Twist()
        for k in range(BURST):
            msg.linear.x = float(k)
            pub.publish(msg)
        polls = 0
        while not taken or taken[-1] != BURST - 1:
            before = len(taken)
            polled.poll()
            polls += 1
            assert len(taken) - before <= 1, "one poll handed over more than one message"
            assert time.monotonic() < deadline, f"the newest message never came: {taken[-5:]}"
            time.sleep(0.001)
        assert taken == sorted(taken)  # in order, none twice
        # Depth 1: what was overwritten before a poll is never handed over (a flood costs polls, not callbacks).
        assert len(taken) < BURST // 2, f"{len(taken)} callbacks for {BURST} messages in {polls} polls"
    finally:
        polled.close()
        sender.destroy_node()
        owner.destroy_node()
        rclpy.try_shutdown(context=context)
