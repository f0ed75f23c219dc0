"""trial_recorder: records a trial's topics to a rosbag2 MCAP bag (recorder.py), the pip world's `ros2 bag record`.

Subscriptions take the serialized bytes (`raw=True`) with each topic's QoS from docs/INTERFACES.md (a transient-
local subscription to /faults, so the faults already in force are in the bag). SIGINT and SIGTERM stop the spin
loop; the bag is then closed (metadata.yaml written) and the message counts logged, before ROS shuts down.
Every `flush_period` the open chunk goes to disk, so a recorder killed outright (SIGKILL, out of memory) leaves
a bag that `trial_reindex BAG` makes whole, short of at most that period. A disk or file error (disk full, a
read-only mount) is one FATAL line and exit code 1, and the bag is closed at the last flush (recorder.BagRecorder).

Each callback drains its subscription's queue (one executor wake-up per message keeps up with about 2 kHz here,
not with a 5 kHz topic), and every message's publication sequence number is checked: what the recorder missed is
counted per topic, logged (rate-limited) while recording and at close, published on /diagnostics (status
"trial_recorder: bag", WARN once anything was missed) and written into the bag's metadata.yaml (custom_data
`dropped`), which trial_report shows.
"""

from __future__ import annotations

import importlib
import sys
import time
from collections.abc import Callable
from pathlib import Path

from ament_index_python import get_package_share_directory
from ament_index_python.packages import PackageNotFoundError
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from impaired_loco_ros.node_main import StartupError, run_node
from impaired_loco_ros.parameters import declare_read_only
from impaired_loco_ros.qos import RELIABLE_QOS
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from impaired_loco_recording.recorder import (
    INTERFACES_PACKAGE,
    TRIAL_TOPICS,
    BagError,
    BagRecorder,
    TopicSpec,
    build_typestore,
    default_bag_dir,
    describe_os_error,
)

FLUSH_PERIOD = 0.5  # s, default of flush_period (config/trial_recorder.yaml)

# Subscriber-side queue of every topic: the contract's publishers keep 10, but a recorder sharing two cores with
# the simulation can stall for tens of ms; a deeper local queue (0.2 s of a 5 kHz topic) absorbs that without
# changing compatibility. A reliable reader acknowledges what its queue holds, so the writers' 10 are not the limit.
RECORD_DEPTH = 1000
DRAIN_MAX = RECORD_DEPTH  # messages one callback takes before the executor turns to the other topics
DROP_LOG_PERIOD = 2.0  # s between two 'missed messages' lines


def _message_class(msgtype: str) -> type:
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def _qos(topic: TopicSpec) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(topic.depth, RECORD_DEPTH),
        reliability=ReliabilityPolicy.RELIABLE if topic.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if topic.transient_local else DurabilityPolicy.VOLATILE,
    )


class TrialRecorderNode(Node):
    def __init__(self, **node_kwargs) -> None:
        """`node_kwargs` go to rclpy's Node (context, parameter_overrides: tests run the node in-process)."""
        super().__init__("trial_recorder", **node_kwargs)
        # output_dir "" = bags/trial_<UTC timestamp> under the working directory (config/trial_recorder.yaml).
        values = declare_read_only(self, {"output_dir": "", "flush_period": FLUSH_PERIOD})
        out, flush_period = str(values["output_dir"]), float(values["flush_period"])
        if not 0.0 < flush_period <= 10.0:
            raise StartupError(f"flush_period must be in (0, 10] s, got {flush_period}")
        path = Path(out) if out else default_bag_dir()
        try:
            msg_dir = Path(get_package_share_directory(INTERFACES_PACKAGE)) / "msg"
            self.bag = BagRecorder(path, TRIAL_TOPICS, build_typestore(msg_dir), publishers=self.count_publishers)
        except (FileExistsError, FileNotFoundError, PackageNotFoundError) as err:
            raise StartupError(str(err)) from None
        except OSError as err:  # a read-only mount, no space, no permission
            raise StartupError(f"cannot create the bag {path}: {describe_os_error(err)}") from None
        self._drains = [self._subscribe(topic) for topic in TRIAL_TOPICS]
        self._dropped_logged: dict[str, int] = {}
        self._last_drop_line = -float("inf")
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE_QOS)
        self.create_timer(flush_period, self._flush)
        self.get_logger().info(f"recording {len(TRIAL_TOPICS)} topics to {path} (to disk every {flush_period} s)")

    def _subscribe(self, topic: TopicSpec) -> Callable[[], None]:
        """Subscribe to `topic`; returns the function that writes what its queue holds now."""
        subscription = None

        def drain() -> None:
            for _ in range(DRAIN_MAX):
                with subscription.handle:
                    taken = subscription.handle.take_message(subscription.msg_type, True)
                if taken is None:
                    return
                record(*taken, drained=True)

        def record(data: bytes, info: dict, drained: bool = False) -> None:
            self.bag.write(topic.name, self.get_clock().now().nanoseconds, data, info["publication_sequence_number"])
            if not drained:
                drain()

        subscription = self.create_subscription(_message_class(topic.msgtype), topic.name, record, _qos(topic),
                                                raw=True)
        return drain

    def _flush(self) -> None:
        self.bag.flush()
        dropped = self.bag.dropped
        self._publish_diagnostics(dropped)
        now = time.monotonic()
        if dropped != self._dropped_logged and now - self._last_drop_line >= DROP_LOG_PERIOD:
            before = self._dropped_logged
            new = {t: n - before.get(t, 0) for t, n in dropped.items() if n != before.get(t)}
            self.get_logger().warn(
                "missed messages (publisher sequence gaps, not in the bag): "
                + ", ".join(f"{t} {n}" for t, n in new.items()) + f"; in all {_listing(dropped)}")
            self._dropped_logged, self._last_drop_line = dropped, now

    def _publish_diagnostics(self, dropped: dict[str, int]) -> None:
        status = DiagnosticStatus(name="trial_recorder: bag", hardware_id=str(self.bag.path))
        missed = sum(dropped.values())
        if missed:
            status.level, status.message = DiagnosticStatus.WARN, f"missed {missed} messages ({_listing(dropped)})"
        else:
            status.level, status.message = DiagnosticStatus.OK, "recording, nothing missed"
        status.values = [KeyValue(key="messages", value=str(sum(self.bag.counts.values()))),
                         KeyValue(key="missed", value=str(missed)),
                         *(KeyValue(key=f"missed {t}", value=str(n)) for t, n in dropped.items())]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def close(self) -> None:
        """Write what the queues still hold, close the bag and log what it holds and what it missed."""
        try:
            for drain in self._drains:
                drain()
            counts = self.bag.close()
        except BagError as err:
            self.get_logger().fatal(f"stopped: {err}")
            return
        if self.bag.failure:
            return  # the FATAL line said what the bag holds
        dropped = self.bag.dropped
        missed = f"; missed {sum(dropped.values())} ({_listing(dropped)})" if dropped else "; missed none"
        self.get_logger().info(f"bag closed: {self.bag.path} ({sum(counts.values())} messages: {_listing(counts)})"
                               f"{missed}")


def _listing(counts: dict[str, int]) -> str:
    return ", ".join(f"{t} {n}" for t, n in counts.items())


def main(args: list[str] | None = None) -> int:
    built: list[TrialRecorderNode] = []

    def build() -> TrialRecorderNode:
        built.append(TrialRecorderNode())
        return built[-1]

    code = run_node("trial_recorder", build, args, errors=(StartupError, BagError))
    # A write that failed while closing (after the spin) is an error exit too.
    return 1 if code == 0 and built and built[0].bag.failure else code


if __name__ == "__main__":
    sys.exit(main())
