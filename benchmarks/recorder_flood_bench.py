"""The trial recorder under a flood: how many of the messages sent it keeps, and whether it reports the rest.

Not a test. The trial_recorder node runs as the stack runs it (its installed executable, its YAML, a private
domain with the launcher's discovery); a second process publishes `--rate` Hz of `--topic` for `--seconds` with
the topic's contract QoS (impaired_loco_ros.qos), each message numbered in linear.x, and counts what it sent.
The recorder is then stopped with SIGINT, as Ctrl-C stops it; the bag is read back: kept = the numbered messages
in the bag, reported = what the recorder's bag metadata (custom_data) says it dropped on that topic.
A run accounts for every message when kept + reported == sent.

    python benchmarks/recorder_flood_bench.py [--rate 5000] [--seconds 5] [--runs 3] [--topic /cmd_vel]
Writes benchmarks/recorder_flood.json and prints the table. Run inside scripts/env.sh (make setup first).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from impaired_loco_bringup.processes import NodeSpec, ProcessGroup, isolated_env
from impaired_loco_ros.interrupts import interrupt_on_signals

OUT = Path(__file__).resolve().parent / "recorder_flood.json"
START_TIMEOUT_S = 60.0  # s for the recorder to open its bag and the sender to see its subscription


def sender(topic: str, rate: float, seconds: float) -> None:
    """Publish rate * seconds numbered Twists once the recorder subscribes; print what was sent as JSON (also the
    sender of test_recorder_flood.py)."""
    import rclpy
    from geometry_msgs.msg import Twist
    from impaired_loco_ros.qos import TOPIC_QOS

    rclpy.init()
    node = rclpy.create_node("recorder_flood_sender")
    pub = node.create_publisher(Twist, topic, TOPIC_QOS[topic])
    deadline = time.monotonic() + START_TIMEOUT_S
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # discovery completes in both directions before the first sample
    print("flooding", flush=True)  # test_recorder_flood stalls the recorder a while after this line
    msg = Twist()
    total = int(rate * seconds)
    start = next_t = time.monotonic()
    for i in range(total):
        msg.linear.x = float(i)
        pub.publish(msg)
        next_t += 1.0 / rate
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    elapsed = time.monotonic() - start
    time.sleep(1.0)  # the reliable writer resends what the reader still lacks before it goes away
    print(json.dumps({"sent": total, "seconds": round(elapsed, 3)}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def read_back(bag: Path, topic: str) -> tuple[list[int], dict]:
    """The numbers of the messages of `topic` in the bag, and the bag's custom_data."""
    import yaml
    from geometry_msgs.msg import Twist
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        wanted = [c for c in reader.connections if c.topic == topic]
        numbers = [int(deserialize_message(raw, Twist).linear.x) for _, _, raw in reader.messages(connections=wanted)]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return numbers, meta.get("custom_data") or {}


def run_once(topic: str, rate: float, seconds: float, work: Path) -> dict:
    bag = work / "bag"
    env = isolated_env()
    env["PYTHONUNBUFFERED"] = "1"
    with ProcessGroup(env=env, log_dir=work) as group:
        recorder = group.start(NodeSpec("impaired_loco_recording", "trial_recorder", "trial_recorder.yaml",
                                        {"output_dir": str(bag)}))
        deadline = time.monotonic() + START_TIMEOUT_S
        while "recording" not in recorder.log_path.read_text() and time.monotonic() < deadline:
            if recorder.process.poll() is not None:
                raise RuntimeError(f"trial_recorder exited: {recorder.log_path.read_text()}")
            time.sleep(0.1)
        out = subprocess.run([sys.executable, __file__, "--role", "sender", "--topic", topic, "--rate", str(rate),
                              "--seconds", str(seconds)], env=env, capture_output=True, text=True,
                             timeout=START_TIMEOUT_S + seconds * 3 + 30, check=True).stdout
        sent = json.loads(out.strip().splitlines()[-1])
        group.stop()
    log = recorder.log_path.read_text()
    numbers, custom = read_back(bag, topic)
    reported = json.loads(custom.get("dropped", "{}")).get(topic, 0)
    kept = len(set(numbers))
    return {
        "sent": sent["sent"], "send_seconds": sent["seconds"], "kept": kept,
        "kept_fraction": round(kept / sent["sent"], 4), "reported_dropped": reported,
        "accounted": kept + reported == sent["sent"], "duplicates": len(numbers) - kept,
        "recorder_close_line": next((line for line in log.splitlines() if "bag closed" in line), ""),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rate", type=float, default=5000.0, help="Hz of the flood")
    parser.add_argument("--seconds", type=float, default=5.0, help="s of the flood")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--topic", default="/cmd_vel", help="a geometry_msgs/Twist topic of the trial")
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--role", choices=("sender",), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == "sender":
        sender(args.topic, args.rate, args.seconds)
        return 0
    interrupt_on_signals()
    results = []
    for k in range(args.runs):
        with tempfile.TemporaryDirectory(prefix="recorder_flood_") as tmp:
            results.append(run_once(args.topic, args.rate, args.seconds, Path(tmp)))
        r = results[-1]
        print(f"run {k + 1}: sent {r['sent']} in {r['send_seconds']} s, kept {r['kept']} "
              f"({100 * r['kept_fraction']:.1f} %), reported dropped {r['reported_dropped']}, "
              f"accounted {r['accounted']}", flush=True)
    report = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "load_average_1min": round(os.getloadavg()[0], 2)},
        "topic": args.topic, "rate_hz": args.rate, "seconds": args.seconds, "results": results,
        "min_kept_fraction": min(r["kept_fraction"] for r in results),
        "all_accounted": all(r["accounted"] for r in results),
    }
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
