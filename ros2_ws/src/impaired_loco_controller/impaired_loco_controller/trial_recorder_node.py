"""trial_recorder: records a trial's topics to a rosbag2 MCAP bag (recorder.py), the pip world's `ros2 bag record`.

Subscriptions take the serialized bytes (`raw=True`) with each topic's QoS from docs/INTERFACES.md (a transient-
local subscription to /faults, so the faults already in force are in the bag). SIGINT and SIGTERM stop the spin
loop; the bag is then closed (metadata.yaml written) and the message counts logged, before ROS shuts down.
Every `flush_period` the open chunk goes to disk, so a recorder killed outright (SIGKILL, out of memory) leaves
a bag that `trial_reindex BAG` makes whole, short of at most that period.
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

FLUSH_PERIOD = 0.5  # s, default of flush_period (config/trial_recorder.yaml)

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
        # output_dir "" = bags/trial_<UTC timestamp> under the working directory (config/trial_recorder.yaml).
        self.declare_parameter("output_dir", "")
        self.declare_parameter("flush_period", FLUSH_PERIOD)
        out = str(self.get_parameter("output_dir").value)
        flush_period = float(self.get_parameter("flush_period").value)
        if not 0.0 < flush_period <= 10.0:
            raise StartupError(f"flush_period must be in (0, 10] s, got {flush_period}")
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
        self.create_timer(flush_period, self.bag.flush)
        self.get_logger().info(f"recording {len(TRIAL_TOPICS)} topics to {path} (to disk every {flush_period} s)")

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
