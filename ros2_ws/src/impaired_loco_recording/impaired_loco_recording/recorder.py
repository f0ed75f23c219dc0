"""Trial recording without ROS: the topics of a trial and a rosbag2 (MCAP) writer for their serialized bytes.

The node (trial_recorder_node.py) subscribes with `raw=True` and hands the CDR bytes here unchanged, so the bag
holds exactly what was on the wire. The bag is what `ros2 bag record -s mcap` writes: a directory with
metadata.yaml (rosbag2 version 9) and one .mcap file whose channels carry the ros2msg schema of each type, so
`ros2 bag info/play`, the `mcap` CLI and Foxglove read it. Message definitions come from rosbags' Jazzy
typestore, plus this project's .msg files for impaired_loco_interfaces.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import json
import os
import shutil
import threading
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import PendingChunk
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.store import Typestore

INTERFACES_PACKAGE: str = "impaired_loco_interfaces"
BAG_VERSION: int = 9  # rosbag2 metadata version of Jazzy
DROPPED_KEY: str = "dropped"  # metadata.yaml custom_data: JSON topic -> messages the recorder missed
# Space taken at open and given back when a write fails or the bag closes, so that a full disk still leaves room
# for the summary and metadata.yaml (schemas, channels, one index entry per chunk: about 1 MiB per hour of trial
# at the default flush period).
RESERVE_BYTES: int = 4 * 2**20
RESERVE_NAME: str = ".trial_recorder_reserve"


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


def read_dropped(bag: Path) -> dict[str, int]:
    """Messages per topic the recorder of `bag` missed, from its metadata.yaml (empty: none, or not recorded)."""
    import yaml

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {str(t): int(n) for t, n in json.loads((info.get("custom_data") or {}).get(DROPPED_KEY, "{}")).items()}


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


class SequenceGaps:
    """Messages missed on one topic, from the publication sequence numbers DDS gives each received message.

    A DDS writer numbers its samples 1, 2, 3, ...; a gap between two numbers received from one writer is samples
    the recorder never got (lost on the way, replaced in a full queue, or taken too late). The message info names
    no writer, so a number continues the stream whose last number is the closest below it. Where that would be a
    gap, `publishers()` (how many publish on the topic now) decides: fewer streams than publishers means a
    publisher not seen before, whose first number is not a gap (the recorder may start after its publisher), and
    streams beyond that count, the least recently used, are of publishers that left. Exact for one publisher, and
    for several whose numbers do not cross; a publisher on the graph not yet heard from (an idle teleop) takes
    the next gap of another for its first number, so that one gap goes uncounted.
    """

    MAX_STREAMS = 64

    def __init__(self) -> None:
        self._streams: list[list[int]] = []  # [last number, when last used]
        self._tick = 0
        self.missed = 0

    def _closest_below(self, sequence: int) -> list[int] | None:
        return max((s for s in self._streams if s[0] < sequence), key=lambda s: s[0], default=None)

    def observe(self, sequence: int, publishers: Callable[[], int] | None = None) -> int:
        """Account for one received number; returns how many this one shows missing (0 for the next in line)."""
        self._tick += 1
        stream = self._closest_below(sequence)
        if stream is not None and sequence - stream[0] > 1 and publishers is not None:
            count = max(publishers(), 1)
            self._streams.sort(key=lambda s: s[1], reverse=True)
            del self._streams[count:]
            stream = self._closest_below(sequence) if len(self._streams) >= count else None
        if stream is None:
            if len(self._streams) >= self.MAX_STREAMS:
                self._streams.remove(min(self._streams, key=lambda s: s[1]))
            self._streams.append([sequence, self._tick])
            return 0
        gap = sequence - stream[0] - 1
        stream[0], stream[1] = sequence, self._tick
        self.missed += gap
        return gap


def valid_sequence(sequence: int | None) -> bool:
    """Whether a middleware gave a real publication sequence number (0 and UINT64_MAX mean 'not supported')."""
    return sequence is not None and 0 < sequence < 2**63


class BagError(RuntimeError):
    """A write of the bag failed (disk full, read-only, I/O error); the message says what the bag holds now."""


def describe_os_error(err: OSError) -> str:
    """'No space left on device (ENOSPC)': the reason of a disk or file error, for one line."""
    name = errno.errorcode.get(err.errno, "") if err.errno else ""
    reason = err.strerror or str(err) or type(err).__name__
    return f"{reason} ({name})" if name else reason


@dataclass
class _OnDisk:
    """What the bag held after the last write that reached the file: the state a failed write rolls back to."""

    offset: int = 0
    chunks: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    writer_counts: dict[int, int] = field(default_factory=dict)
    channel_stats: dict[int, int] = field(default_factory=dict)
    times: tuple[int, int, int, int] = (0, 0, 0, 0)


class BagRecorder:
    """Writes serialized messages of `topics` to a new rosbag2 MCAP bag at `path`; thread-safe; close() once.

    Crash safety: rosbags' MCAP writer keeps messages in an open chunk of up to 1 MiB (several seconds of a
    trial) in memory, and writes the summary only on close. `flush()` (the node calls it every flush_period)
    writes the open chunk out and flushes the file, so a recorder that is killed loses at most that period; the
    first one, at open, puts the schemas and channels on disk. bag_reindex then rebuilds the summary and
    metadata.yaml from the data section.

    Disk errors: a write or flush the file refuses (disk full, a read-only remount, an I/O error) ends the
    recording. The file is cut back to the end of the last flush, the space reserved at open is given back, and
    the bag is closed there (summary and metadata.yaml), so it opens as it is with everything up to that flush;
    then BagError says so. Where even that cannot be written, the bag is left for trial_reindex and BagError
    says that.

    Missed messages: `write(..., sequence=)` takes the publisher's sequence number; the gaps are counted per topic
    (`dropped`) and written into metadata.yaml's custom_data at close.
    """

    def __init__(self, path: Path, topics: tuple[TopicSpec, ...], typestore: Typestore,
                 reserve_bytes: int = RESERVE_BYTES, publishers: Callable[[str], int] | None = None) -> None:
        """`publishers(topic)`: how many publish on it now (the node asks the graph), for SequenceGaps.

        Raises FileExistsError when `path` exists (a bag is never appended to or overwritten), and OSError when
        the bag or its reserve cannot be written (read-only, no space)."""
        if path.exists():
            raise FileExistsError(f"{path} exists; give a new output directory")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self.counts: dict[str, int] = {t.name: 0 for t in topics}
        self._gaps: dict[str, SequenceGaps] = {t.name: SequenceGaps() for t in topics}
        self._publishers = publishers
        self._lock = threading.Lock()
        self._closed = False
        self._on_disk = _OnDisk()
        self.failure: str | None = None  # why the recording ended early, when it did
        self._reserve = path / RESERVE_NAME
        try:
            _reserve(self._reserve, reserve_bytes)
            self._connections = {
                t.name: self._writer.add_connection(
                    t.name, t.msgtype, typestore=typestore, serialization_format="cdr",
                    offered_qos_profiles=[qos_profile(t)],
                )
                for t in topics
            }
            self._flush()  # the schemas and channels
        except OSError:
            # Nothing was recorded: leave no half-made bag directory behind (it would refuse the next start).
            with contextlib.suppress(Exception):
                self._writer.abort()
            shutil.rmtree(path, ignore_errors=True)
            raise

    @property
    def dropped(self) -> dict[str, int]:
        """Messages missed per topic (publisher sequence gaps), for the topics that missed any."""
        return {topic: gaps.missed for topic, gaps in self._gaps.items() if gaps.missed}

    def flush(self) -> None:
        """Write the open chunk (if it holds anything) to the file and flush it to the OS; ignored once closed.

        Raises:
            BagError: when the file refused the write (the bag is then closed at the last flush).
        """
        with self._lock:
            if self._closed:
                return
            try:
                self._flush()
            except OSError as err:
                self._fail(err)

    def write(self, topic: str, timestamp_ns: int, data: bytes, sequence: int | None = None) -> None:
        """Append one serialized message (received at `timestamp_ns`, publication `sequence` if known); ignored
        once closed.

        Raises:
            BagError: when the file refused the write (the bag is then closed at the last flush).
        """
        with self._lock:
            if self._closed:
                return
            if valid_sequence(sequence):
                count = self._publishers
                self._gaps[topic].observe(sequence, None if count is None else lambda: count(topic))
            self.counts[topic] += 1
            try:
                self._writer.write(self._connections[topic], timestamp_ns, data)
            except OSError as err:  # a full 1 MiB chunk went to the file
                self._fail(err)

    def close(self) -> dict[str, int]:
        """Finish the MCAP file and write metadata.yaml; returns the message count per topic.

        Raises:
            BagError: when the file refused the last writes (the bag is then closed at the last flush).
        """
        with self._lock:
            if not self._closed:
                try:
                    self._flush()
                    self._release_reserve()
                    self._finish()
                except OSError as err:
                    self._fail(err)
            return dict(self.counts)

    def _flush(self) -> None:
        storage = self._writer.storage
        # rosbags 0.11's MCAP storage: `chunk` is the open chunk, `close_chunk` writes it, `bio` the file.
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        self._mark_on_disk()

    def _mark_on_disk(self) -> None:
        storage, writer = self._writer.storage, self._writer
        self._on_disk = _OnDisk(
            offset=storage.bio.tell(), chunks=len(storage.chunks), counts=dict(self.counts),
            writer_counts=dict(writer.counts), channel_stats=dict(storage.channel_stats),
            times=(writer.min_timestamp, writer.max_timestamp, storage.message_start_time, storage.message_end_time),
        )

    def _finish(self) -> None:
        """Summary and metadata.yaml, with what was missed; the bag is closed after this."""
        self._closed = True
        if self.dropped:
            self._writer.set_custom_data(DROPPED_KEY, json.dumps(self.dropped))
        self._writer.close()

    def _release_reserve(self) -> None:
        with contextlib.suppress(OSError):
            self._reserve.unlink(missing_ok=True)

    def _fail(self, err: OSError) -> None:
        """Cut the file back to the last flush and close the bag there; raise BagError saying what it holds."""
        self._closed = True
        reason = describe_os_error(err)
        kept = self._on_disk
        lost = sum(self.counts.values()) - sum(kept.counts.values())
        self.counts = dict(kept.counts)
        self._release_reserve()
        storage = self._writer.storage
        try:
            if storage is None:  # the MCAP file is whole; only metadata.yaml failed
                raise err
            with contextlib.suppress(OSError):
                storage.bio.close()  # flushing its buffer may fail again; the descriptor is closed anyway
            bio = storage.path.open("r+b")
            bio.truncate(kept.offset)
            bio.seek(kept.offset)
            storage.bio = bio
            storage.chunks = storage.chunks[: kept.chunks]
            storage.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))
            storage.channel_stats = dict(kept.channel_stats)
            self._writer.counts = defaultdict(int, kept.writer_counts)
            (self._writer.min_timestamp, self._writer.max_timestamp,
             storage.message_start_time, storage.message_end_time) = kept.times
            self._finish()
        except OSError as again:
            with contextlib.suppress(Exception):
                self._writer.abort()
            self.failure = (f"cannot write {self.path}: {reason}; recording stopped. The bag is not closed "
                            f"({describe_os_error(again)}): once the disk is writable, run trial_reindex {self.path}")
            raise BagError(self.failure) from None
        self.failure = (f"cannot write {self.path}: {reason}; recording stopped. The bag is closed and readable "
                        f"with the {sum(kept.counts.values())} messages up to the last flush ({lost} after it lost)")
        raise BagError(self.failure) from None


def _reserve(path: Path, size: int) -> None:
    """A file of `size` bytes whose blocks are allocated (not a sparse file), to give back when space runs out."""
    if size <= 0:
        return
    with path.open("wb") as file:
        try:
            os.posix_fallocate(file.fileno(), 0, size)
        except OSError as err:
            if err.errno not in (errno.EOPNOTSUPP, errno.EINVAL):
                raise
            file.write(bytes(size))  # a file system without fallocate: write the blocks
