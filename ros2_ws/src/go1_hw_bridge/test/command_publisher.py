"""A stand-in for the policy node: publishes /joint_commands at a fixed rate until killed.

    python command_publisher.py [--rate 50] [--burst 1] [--kp 35] [--nan-after N] [--q-offset RAD] [--stamp-age S]
Holds robot_spec.DEFAULT_JOINT_POS (+ --q-offset) with kp/kd; with --nan-after N the N-th and later messages
carry a NaN; --stamp-age S stamps each message S seconds in the past (a replayed bag); --burst N sends N messages
back to back at each tick (a flood that a loaded machine cannot slow down by delaying the publisher's wake-ups).
"""

from __future__ import annotations

import argparse
import time

import rclpy
from rclpy.duration import Duration
from impaired_loco_interfaces.msg import JointCommand
from impaired_loco_ros.qos import SENSOR_QOS

from impaired_loco import robot_spec as spec


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--kp", type=float, default=spec.POLICY_KP)
    ap.add_argument("--nan-after", type=int, default=0)
    ap.add_argument("--q-offset", type=float, default=0.0)
    ap.add_argument("--stamp-age", type=float, default=0.0)
    ap.add_argument("--burst", type=int, default=1)
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node("command_publisher")
    pub = node.create_publisher(JointCommand, "/joint_commands", SENSOR_QOS)
    msg = JointCommand()
    msg.q = spec.DEFAULT_JOINT_POS + args.q_offset
    msg.kp[:] = args.kp
    msg.kd[:] = spec.POLICY_KD
    period, sent = 1.0 / args.rate, 0
    deadline = time.monotonic()
    print("publishing", flush=True)
    try:
        while rclpy.ok():
            sent += 1
            if args.nan_after and sent >= args.nan_after:
                msg.q[5] = float("nan")
            for _ in range(args.burst):  # each stamped when sent: a loaded machine can stretch a burst past 100 ms
                msg.header.stamp = (node.get_clock().now() - Duration(seconds=args.stamp_age)).to_msg()
                pub.publish(msg)
            deadline += period
            time.sleep(max(0.0, deadline - time.monotonic()))
    except KeyboardInterrupt:
        pass
    except Exception:  # noqa: BLE001
        # SIGINT shuts the context down at once, and the KeyboardInterrupt comes a few bytecodes later: a publish
        # in between fails with "publisher's context is invalid" (a traceback in a clean stop, seen under load).
        if rclpy.ok():
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()

if __name__ == "__main__":
    main()
