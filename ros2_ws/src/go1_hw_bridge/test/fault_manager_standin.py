"""A stand-in for the fault manager: a node named fault_manager repeating one /faults at 2 Hz until killed.

    python fault_manager_standin.py JOINT MODE
JOINT a robot_spec short name, MODE a FaultState mode number (0 clears). Prints 'matched T' once a subscriber
has matched its publisher, T its time.monotonic() (one clock for every process of the host), then publishes.
"""

from __future__ import annotations

import math
import sys
import time

import rclpy
from impaired_loco_interfaces.msg import FaultState
from impaired_loco_ros.qos import FAULTS_QOS

from impaired_loco import robot_spec as spec

PERIOD = 0.5  # s: the fault manager's 2 Hz


def main() -> None:
    joint, mode = spec.resolve_joint(sys.argv[1]).index, int(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("fault_manager")
    pub = node.create_publisher(FaultState, "/faults", FAULTS_QOS)
    while pub.get_subscription_count() == 0:
        time.sleep(0.01)
    print(f"matched {time.monotonic():.6f}", flush=True)
    msg = FaultState()
    msg.lock_position[:] = math.nan
    msg.mode[joint] = mode
    while True:
        msg.header.stamp = msg.onset[joint] = node.get_clock().now().to_msg()
        pub.publish(msg)
        time.sleep(PERIOD)


if __name__ == "__main__":
    main()
