"""trial_recorder: records a trial's topics to a rosbag2 MCAP bag (recorder.py), the pip world's `ros2 bag record`.

Subscriptions take the serialized bytes (`raw=True`) with each topic's QoS from docs/INTERFACES.md (a transient-
local subscription to /faults, so the faults already in force are in the bag). SIGINT and SIGTERM stop the spin
loop; the bag is then closed (metadata.yaml written) and the message counts logged, before ROS shuts down.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from pathlib import Path

from ament_index_python import get_package_share_directory
from ament_index_python.packages import PackageNotFoundError
from impaired_loco_ros.node_main import StartupError, run_node
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from impaired_loco_controller.recorder import (
    INTERFACES_PACKAGE,
    TRIAL_TOPICS,
    BagRecorder,
    TopicSpec,
    build_typestore,
    default_bag_dir,
)

# Subscriber-side queue of best-effort topics: the contract's publishers keep 10, but a recorder sharing two cores
# with the simulation can stall for tens of ms; a deeper local queue absorbs that without changing compatibility.
SENSOR_RECORD_DEPTH = 100


def _message_class(msgtype: str) -> type:
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def _qos(topic: TopicSpec) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=topic.depth if topic.reliable else max(topic.depth, SENSOR_RECORD_DEPTH),
        reliability=ReliabilityPolicy.RELIABLE if topic.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if topic.transient_local else DurabilityPolicy.VOLATILE,
    )



class TrialRecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("trial_recorder")
        # The one parameter: "" = bags/trial_<UTC timestamp> under the working directory (config/trial_recorder.yaml).
        self.declare_parameter("output_dir", "")
        out = str(self.get_parameter("output_dir").value)
        path = Path(out) if out else default_bag_dir()
        try:
            msg_dir = Path(get_package_share_directory(INTERFACES_PACKAGE)) / "msg"
            self.bag = BagRecorder(path, TRIAL_TOPICS, build_typestore(msg_dir))
        except (FileExistsError, FileNotFoundError, PackageNotFoundError) as err:
            raise StartupError(str(err)) from None
        for topic in TRIAL_TOPICS:
            self.create_subscription(
                _message_class(topic.msgtype), topic.name, self._writer_for(topic.name), _qos(topic), raw=True
            )
        self.get_logger().info(f"recording {len(TRIAL_TOPICS)} topics to {path}")

    def _writer_for(self, topic: str) -> Callable[[bytes], None]:
        def write(data: bytes) -> None:
            self.bag.write(topic, self.get_clock().now().nanoseconds, data)

        return write

    def close(self) -> None:
        """Close the bag and log what it holds."""
        counts = self.bag.close()
        summary = ", ".join(f"{t} {n}" for t, n in counts.items())
        self.get_logger().info(f"bag closed: {self.bag.path} ({sum(counts.values())} messages: {summary})")


def main(args: list[str] | None = None) -> int:
    return run_node("trial_recorder", TrialRecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
