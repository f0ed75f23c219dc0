"""Disk and file errors: a full disk or a read-only mount is one line, and the bag that is left opens.

The full and read-only file systems are small tmpfs mounts made by the test (it needs CAP_SYS_ADMIN, as root in
a container has; elsewhere those tests skip). A read-only remount under an open bag is refused by the kernel
(EBUSY), so that case injects EROFS at the file instead.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ament_index_python import get_package_share_directory
from rclpy.serialization import deserialize_message, serialize_message
from nav_msgs.msg import Odometry
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState

from impaired_loco_bringup.processes import NodeSpec, ProcessGroup, isolated_env
from impaired_loco_recording import bag_reindex, trial_report
from impaired_loco_recording.recorder import RESERVE_NAME, TRIAL_TOPICS, BagError, BagRecorder, build_typestore

BIG = 2000  # positions per JointState: 16 kB a message


@pytest.fixture(scope="module")
def typestore():
    return build_typestore(Path(get_package_share_directory("impaired_loco_interfaces")) / "msg")


def _mount(where: Path, options: str) -> None:
    where.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)], capture_output=True,
                          text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.strip() or done.returncode}): needs CAP_SYS_ADMIN")


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MiB file system; remount(ro) makes it read-only."""
    where = tmp_path / "disk"
    _mount(where, "size=2m")

    def remount(options: str) -> None:
        subprocess.run(["mount", "-o", f"remount,{options}", str(where)], check=True)

    yield where, remount
    subprocess.run(["umount", "-l", str(where)], check=False)


def _state(i: int, size: int = BIG) -> bytes:
    return serialize_message(JointState(name=["FR_hip_joint"], position=[float(i)] * size))


def _positions(bag: Path) -> list[float]:
    with Reader(bag) as reader:
        return [deserialize_message(raw, JointState).position[0] for c, _, raw in reader.messages()
                if c.topic == "/joint_states"]


def _fill(recorder: BagRecorder, flush_every: int = 10) -> tuple[int, BagError]:
    """Write numbered messages, flushing every `flush_every`, until the disk refuses; (flushed count, error)."""
    flushed = 0
    for i in range(10_000):
        try:
            recorder.write("/joint_states", 1_000_000 * (i + 1), _state(i))
            if i % flush_every == flush_every - 1:
                recorder.flush()
                flushed = i + 1
        except BagError as err:
            return flushed, err
    raise AssertionError("the 2 MiB disk never filled")


def test_a_full_disk_closes_the_bag_at_the_last_flush(small_disk, typestore):
    disk, _ = small_disk
    bag = disk / "trial"
    recorder = BagRecorder(bag, TRIAL_TOPICS, typestore, reserve_bytes=256 * 1024)
    flushed, err = _fill(recorder)
    assert flushed > 0
    assert "No space left on device (ENOSPC)" in str(err) and "closed and readable" in str(err)
    assert "\n" not in str(err)
    # The bag opens as it is, with every message up to the last flush, in order, and no reserve left behind.
    assert bag_reindex.is_indexed(bag)
    assert _positions(bag) == [float(i) for i in range(flushed)]
    assert recorder.close()["/joint_states"] == flushed  # closing again is harmless and says what it holds
    assert not (bag / RESERVE_NAME).exists()
    recorder.write("/joint_states", 1, _state(0))  # after the failure: ignored, not a second error


def test_a_full_disk_at_close_still_leaves_a_readable_bag(small_disk, typestore):
    disk, _ = small_disk
    bag = disk / "trial"
    recorder = BagRecorder(bag, TRIAL_TOPICS, typestore, reserve_bytes=256 * 1024)
    filler = disk / "filler"
    for i in range(20):
        recorder.write("/joint_states", 1_000_000 * (i + 1), _state(i))
    recorder.flush()
    flushed = 20
    for i in range(20, 60):  # in memory only
        recorder.write("/joint_states", 1_000_000 * (i + 1), _state(i))
    with filler.open("wb") as f:  # someone else takes the rest of the disk
        try:
            while True:
                f.write(bytes(64 * 1024))
                f.flush()
        except OSError:
            pass
    with pytest.raises(BagError, match="ENOSPC.*closed and readable"):
        recorder.close()
    assert _positions(bag) == [float(i) for i in range(flushed)]


def test_too_little_space_to_start_is_an_error_and_leaves_no_directory(small_disk, typestore):
    disk, _ = small_disk
    with pytest.raises(OSError) as info:
        BagRecorder(disk / "trial", TRIAL_TOPICS, typestore, reserve_bytes=4 * 2**20)
    assert info.value.errno == errno.ENOSPC
    assert not (disk / "trial").exists()  # a retry with more space is not refused as 'exists'


def test_a_read_only_error_mid_trial_leaves_a_bag_for_trial_reindex(tmp_path, typestore, monkeypatch):
    bag = tmp_path / "trial"
    recorder = BagRecorder(bag, TRIAL_TOPICS, typestore)
    for i in range(30):
        recorder.write("/joint_states", 1_000_000 * (i + 1), _state(i, 10))
    recorder.flush()
    storage = recorder._writer.storage

    class ReadOnly:
        """The file after the mount went read-only: every write and the reopen fail with EROFS."""

        def __init__(self, real):
            self.real = real

        def write(self, data):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS))

        flush = write

        def tell(self):
            return self.real.tell()

        def close(self):
            self.real.close()

    storage.bio = ReadOnly(storage.bio)
    real_open = Path.open

    def refuse(self, mode="r", *args, **kwargs):
        if "+" in mode or "w" in mode:
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))
        return real_open(self, mode, *args, **kwargs)

    monkeypatch.setattr(Path, "open", refuse)
    recorder.write("/joint_states", 99_000_000, _state(99, 10))
    with pytest.raises(BagError) as info:
        recorder.flush()
    monkeypatch.undo()
    message = str(info.value)
    assert "Read-only file system (EROFS)" in message and f"run trial_reindex {bag}" in message
    assert "\n" not in message
    assert recorder.close()["/joint_states"] == 30
    # Once the disk is writable again, trial_reindex gets back everything that was flushed.
    rebuilt = bag_reindex.reindex(bag, typestore)
    assert rebuilt.counts["/joint_states"] == 30
    assert _positions(bag) == [float(i) for i in range(30)]


def _killed_bag(where: Path, typestore, messages: int) -> Path:
    bag = where / "trial"
    recorder = BagRecorder(bag, TRIAL_TOPICS, typestore, reserve_bytes=0)
    for i in range(messages):
        recorder.write("/joint_states", 1_000_000 * (i + 1), _state(i, 10))
    recorder.flush()
    # SIGKILL now: nothing more reaches the file (the recorder object is dropped without close()).
    recorder._writer.storage.bio.close()
    recorder._closed = True
    return bag


def test_trial_reindex_on_a_full_disk_is_one_line_and_leaves_the_bag(small_disk, typestore, capsys):
    disk, _ = small_disk
    bag = _killed_bag(disk, typestore, 400)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    filler = disk / "filler"
    with filler.open("wb") as f:
        try:
            while True:
                f.write(bytes(16 * 1024))
                f.flush()
        except OSError:
            pass
    assert bag_reindex.main([str(bag)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("trial_reindex: cannot write the rebuilt bag") and "ENOSPC" in err and "\n" not in err
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before  # unchanged
    assert not (disk / "trial.reindex-tmp").exists()
    filler.unlink()
    assert bag_reindex.main([str(bag)]) == 0
    assert _positions(bag) == [float(i) for i in range(400)]


def test_read_only_mount_reindex_report_and_recorder_are_one_line(small_disk, typestore, capsys):
    disk, remount = small_disk
    bag = _killed_bag(disk, typestore, 20)
    closed = disk / "closed"
    recorder = BagRecorder(closed, TRIAL_TOPICS, typestore, reserve_bytes=0)
    for i in range(10):
        recorder.write("/odom", 1_000_000 * (i + 1), serialize_message(Odometry()))
    recorder.close()
    remount("ro")

    assert bag_reindex.main([str(bag)]) == 1
    err = capsys.readouterr().err.strip()
    assert "Read-only file system (EROFS)" in err and "\n" not in err

    # trial_report reads the bag, and says in one line that the plot beside it cannot be written.
    assert trial_report.main([str(closed)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("trial_report: cannot write the plot") and "EROFS" in err and "\n" not in err

    with pytest.raises(OSError) as info:
        BagRecorder(disk / "new", TRIAL_TOPICS, typestore)
    assert info.value.errno == errno.EROFS


def _recorder_log(bag: Path, tmp_path: Path, publish: str, seconds: float) -> tuple[int, str]:
    """Run the trial_recorder node into `bag` while a publisher runs `publish`; (exit code, its log)."""
    env = isolated_env()
    env["PYTHONUNBUFFERED"] = "1"
    with ProcessGroup(env=env, log_dir=tmp_path) as group:
        recorder = group.start(NodeSpec("impaired_loco_recording", "trial_recorder", "trial_recorder.yaml",
                                        {"output_dir": str(bag)}))
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and recorder.process.poll() is None \
                and "recording" not in recorder.log_path.read_text():
            time.sleep(0.1)
        if recorder.process.poll() is None:
            sender = group.start([sys.executable, "-c", publish, str(seconds)], "sender")
            deadline = time.monotonic() + seconds + 60
            while recorder.process.poll() is None and sender.process.poll() is None and time.monotonic() < deadline:
                time.sleep(0.1)
        codes = group.stop(["trial_recorder"])
    return codes["trial_recorder"], recorder.log_path.read_text()


FLOOD_STATES = """
import sys, time, rclpy
from impaired_loco_ros.qos import SENSOR_QOS
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node("disk_filler")
pub = node.create_publisher(JointState, "/joint_states", SENSOR_QOS)
while pub.get_subscription_count() == 0:
    time.sleep(0.05)
msg = JointState(position=[0.5] * 2000)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    pub.publish(msg)
    time.sleep(0.002)
"""


def test_the_node_on_a_disk_that_fills_exits_1_with_one_line(tmp_path):
    disk = tmp_path / "disk"
    _mount(disk, "size=8m")
    try:
        bag = disk / "trial"
        code, log = _recorder_log(bag, tmp_path, FLOOD_STATES, 30.0)
        assert code == 1, log
        assert "Traceback" not in log
        fatal = [line for line in log.splitlines() if "FATAL" in line]
        assert len(fatal) == 1 and "ENOSPC" in fatal[0] and "closed and readable" in fatal[0], log
        assert bag_reindex.is_indexed(bag) and len(_positions(bag)) > 0
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def test_the_node_on_a_read_only_mount_refuses_to_start_in_one_line(tmp_path):
    disk = tmp_path / "disk"
    _mount(disk, "size=1m,ro")
    try:
        code, log = _recorder_log(disk / "trial", tmp_path, "", 0.0)
        assert code == 1 and "Traceback" not in log, log
        fatal = [line for line in log.splitlines() if "FATAL" in line]
        assert len(fatal) == 1 and "cannot create the bag" in fatal[0] and "EROFS" in fatal[0], log
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)
