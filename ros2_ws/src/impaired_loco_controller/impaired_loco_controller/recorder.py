"""Trial recording without ROS: the topics of a trial and a rosbag2 (MCAP) writer for their serialized bytes.

The node (trial_recorder_node.py) subscribes with `raw=True` and hands the CDR bytes here unchanged, so the bag
holds exactly what was on the wire. The bag is what `ros2 bag record -s mcap` writes: a directory with
metadata.yaml (rosbag2 version 9) and one .mcap file whose channels carry the ros2msg schema of each type, so
`ros2 bag info/play`, the `mcap` CLI and Foxglove read it. Message definitions come from rosbags' Jazzy
typestore, plus this project's .msg files for impaired_loco_interfaces.
"""

from __future__ import annotations

import datetime
import threading
from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.store import Typestore

INTERFACES_PACKAGE: str = "impaired_loco_interfaces"
BAG_VERSION: int = 9  # rosbag2 metadata version of Jazzy


@dataclass(frozen=True)
class TopicSpec:
    """One recorded topic and the QoS of docs/INTERFACES.md."""

    name: str
    msgtype: str  # e.g. "sensor_msgs/msg/JointState"
    reliable: bool
    transient_local: bool = False
    depth: int = 10


# The trial topics, with the QoS of docs/INTERFACES.md: sensor data best effort, the rest reliable, /faults latched.
TRIAL_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec("/low_state", f"{INTERFACES_PACKAGE}/msg/LowState", reliable=False),  # every bridge tick
    TopicSpec("/joint_states", "sensor_msgs/msg/JointState", reliable=False),  # these three at state_topics_rate
    TopicSpec("/imu/data", "sensor_msgs/msg/Imu", reliable=False),
    TopicSpec("/foot_contacts", f"{INTERFACES_PACKAGE}/msg/FootContacts", reliable=False),
    TopicSpec("/odom", "nav_msgs/msg/Odometry", reliable=False),
    TopicSpec("/cmd_vel", "geometry_msgs/msg/Twist", reliable=True),
    TopicSpec("/joint_commands", f"{INTERFACES_PACKAGE}/msg/JointCommand", reliable=False),
    TopicSpec("/faults", f"{INTERFACES_PACKAGE}/msg/FaultState", reliable=True, transient_local=True, depth=1),
    TopicSpec("/joint_status", f"{INTERFACES_PACKAGE}/msg/JointStatusEstimate", reliable=True),
    TopicSpec("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", reliable=True),
    # The robot in 3D when the bag is opened in Foxglove or RViz, and the operator's joystick.
    TopicSpec("/tf", "tf2_msgs/msg/TFMessage", reliable=True, depth=100),
    TopicSpec("/tf_static", "tf2_msgs/msg/TFMessage", reliable=True, transient_local=True, depth=1),
    TopicSpec("/robot_description", "std_msgs/msg/String", reliable=True, transient_local=True, depth=1),
    TopicSpec("/joy", "sensor_msgs/msg/Joy", reliable=False),
)


def default_bag_dir(now: datetime.datetime | None = None) -> Path:
    """bags/trial_<UTC timestamp>, e.g. bags/trial_20261213T221530Z (relative to the working directory)."""
    now = now or datetime.datetime.now(datetime.timezone.utc)
    return Path("bags") / f"trial_{now.strftime('%Y%m%dT%H%M%SZ')}"


def build_typestore(interface_msg_dir: Path) -> Typestore:
    """Jazzy's standard types plus the project's messages, read from `<share>/impaired_loco_interfaces/msg`.

    Raises:
        FileNotFoundError: when the directory holds no .msg files (interfaces not built or not sourced).
    """
    files = sorted(interface_msg_dir.glob("*.msg"))
    if not files:
        raise FileNotFoundError(f"no .msg files in {interface_msg_dir}: build and source ros2_ws first")
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in files:
        types.update(get_types_from_msg(path.read_text(), f"{INTERFACES_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


def qos_profile(topic: TopicSpec) -> Qos:
    """The rosbags QoS record of `topic` (what metadata.yaml lists as offered_qos_profiles)."""
    zero = QosTime(sec=0, nsec=0)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=topic.depth,
        reliability=QosReliability.RELIABLE if topic.reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if topic.transient_local else QosDurability.VOLATILE,
        deadline=zero,
        lifespan=zero,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )


class BagRecorder:
    """Writes serialized messages of `topics` to a new rosbag2 MCAP bag at `path`; thread-safe; close() once.

    Crash safety: rosbags' MCAP writer keeps messages in an open chunk of up to 1 MiB (several seconds of a
    trial) in memory, and writes the summary only on close. `flush()` (the node calls it every flush_period)
    writes the open chunk out and flushes the file, so a recorder that is killed loses at most that period; the
    first one, at open, puts the schemas and channels on disk. bag_reindex then rebuilds the summary and
    metadata.yaml from the data section.
    """

    def __init__(self, path: Path, topics: tuple[TopicSpec, ...], typestore: Typestore) -> None:
        """Raises FileExistsError when `path` exists (a bag is never appended to or overwritten)."""
        if path.exists():
            raise FileExistsError(f"{path} exists; give a new output directory")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {
            t.name: self._writer.add_connection(
                t.name, t.msgtype, typestore=typestore, serialization_format="cdr",
                offered_qos_profiles=[qos_profile(t)],
            )
            for t in topics
        }
        self.counts: dict[str, int] = {t.name: 0 for t in topics}
        self._lock = threading.Lock()
        self._closed = False
        self.flush()

    def flush(self) -> None:
        """Write the open chunk (if it holds anything) to the file and flush it to the OS; ignored once closed."""
        with self._lock:
            if self._closed:
                return
            # rosbags 0.11's MCAP storage: `chunk` is the open chunk, `close_chunk` writes it, `bio` the file.
            storage = self._writer.storage
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Append one serialized message (received at `timestamp_ns`); ignored once closed."""
        with self._lock:
            if self._closed:
                return
            self._writer.write(self._connections[topic], timestamp_ns, data)
            self.counts[topic] += 1

    def close(self) -> dict[str, int]:
        """Finish the MCAP file and write metadata.yaml; returns the message count per topic."""
        with self._lock:
            if not self._closed:
                self._closed = True
                self._writer.close()
            return dict(self.counts)
