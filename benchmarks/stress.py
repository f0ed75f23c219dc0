"""Load for the runtime's benchmarks and stress tests: message floods and busy CPUs, as separate processes.

    python benchmarks/stress.py flood --topic /cmd_vel --rate 5000 [--seconds 10] [--vx 1.0]
    python benchmarks/stress.py flood --topic /faults --rate 5000
    python benchmarks/stress.py burn [--seconds 600]

`flood` publishes at `--rate` Hz on a topic the stack subscribes to, with the topic's QoS of docs/INTERFACES.md
and a harmless value (the walking command on /cmd_vel, "no faults" on /faults), so that what it measures is the
cost of the messages, not a change of behaviour; it prints the rate it reached. `burn` keeps one core busy at
normal priority (start one per core), as other jobs on the robot's computer would.
Run inside scripts/env.sh, on the ROS_DOMAIN_ID of the stack under test.
"""

from __future__ import annotations

import argparse
import sys
import time

FLOOD_TOPICS = ("/cmd_vel", "/faults")
# How the line starts that each load prints once its work begins: on a loaded machine a flood's rclpy import and
# discovery take seconds, and a benchmark that timed its window from the process start measured a walk with no
# flood in it.
STARTED = "started"


def flood(topic: str, rate: float, seconds: float, vx: float) -> int:
    import rclpy
    from geometry_msgs.msg import Twist
    from impaired_loco_interfaces.msg import FaultState
    from impaired_loco_ros.qos import FAULTS_QOS, RELIABLE_QOS

    rclpy.init()
    node = rclpy.create_node("stress_flood")
    if topic == "/cmd_vel":
        pub, msg = node.create_publisher(Twist, topic, RELIABLE_QOS), Twist()
        msg.linear.x = vx
    else:
        pub, msg = node.create_publisher(FaultState, topic, FAULTS_QOS), FaultState()
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    period, sent = 1.0 / rate, 0
    print(f"{STARTED}: flood {topic} at {rate:.0f} Hz", flush=True)
    start = time.perf_counter()
    end = start + seconds
    next_t = start
    try:
        while (now := time.perf_counter()) < end:
            if now >= next_t:
                pub.publish(msg)
                sent += 1
                # Absolute grid; after a stall it catches up in a burst, as a misbehaving publisher would.
                next_t += period
            elif next_t - now > 2e-4:
                time.sleep(next_t - now - 1e-4)
    except KeyboardInterrupt:
        pass  # stopped with the stack under test: still say what was reached
    elapsed = time.perf_counter() - start
    print(f"flood {topic}: {sent} messages in {elapsed:.2f} s = {sent / elapsed:.0f} Hz", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def burn(seconds: float) -> int:
    print(f"{STARTED}: burn", flush=True)
    end = time.monotonic() + seconds
    x = 0
    while time.monotonic() < end:
        for _ in range(10_000):
            x += 1
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="what", required=True)
    f = sub.add_parser("flood", help="publish at a high rate on a subscribed topic")
    f.add_argument("--topic", choices=FLOOD_TOPICS, default="/cmd_vel")
    f.add_argument("--rate", type=float, default=5000.0, help="Hz")
    f.add_argument("--seconds", type=float, default=10.0)
    f.add_argument("--vx", type=float, default=1.0, help="m/s carried by a /cmd_vel flood")
    b = sub.add_parser("burn", help="keep one core busy at normal priority")
    b.add_argument("--seconds", type=float, default=600.0)
    args = parser.parse_args(argv)
    if args.what == "flood":
        return flood(args.topic, args.rate, args.seconds, args.vx)
    return burn(args.seconds)


if __name__ == "__main__":
    sys.exit(main())
