"""A bag whose recorder was killed: what flush() put on disk survives, and bag_reindex makes the bag whole."""

import shutil
from pathlib import Path

import pytest
from ament_index_python import get_package_share_directory
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState

from impaired_loco_recording import bag_reindex, trial_report
from impaired_loco_recording.recorder import TRIAL_TOPICS, BagRecorder, build_typestore


@pytest.fixture(scope="module")
def typestore():
    return build_typestore(Path(get_package_share_directory("impaired_loco_interfaces")) / "msg")


def _state(i: int) -> bytes:
    return serialize_message(JointState(name=["FR_hip_joint"], position=[float(i)]))


def _killed_bag(tmp_path: Path, typestore, flushed: int, unflushed: int, cut: int = 0) -> Path:
    """The bag as a SIGKILL leaves it: `flushed` messages written out, `unflushed` still in memory; `cut`
    bytes of the last chunk missing (killed while writing it)."""
    bag = tmp_path / "trial"
    rec = BagRecorder(bag, TRIAL_TOPICS, typestore)
    for i in range(flushed):
        rec.write("/joint_states", 1_000_000 * (i + 1), _state(i))
        if i % 10 == 9:
            rec.flush()
    rec.flush()
    for i in range(flushed, flushed + unflushed):
        rec.write("/joint_states", 1_000_000 * (i + 1), _state(i))
    # What is on disk now is what a SIGKILL leaves; the recorder object is dropped without close().
    copy = tmp_path / "killed"
    copy.mkdir()
    (mcap_file,) = bag.glob("*.mcap")
    data = mcap_file.read_bytes()
    (copy / mcap_file.name).write_bytes(data[: len(data) - cut])
    return copy


def test_a_killed_bag_cannot_be_opened_and_reindex_recovers_what_was_flushed(tmp_path, typestore):
    bag = _killed_bag(tmp_path, typestore, flushed=35, unflushed=7)
    assert not bag_reindex.is_indexed(bag)
    rebuilt = bag_reindex.reindex(bag, typestore)
    assert rebuilt.counts["/joint_states"] == 35 and rebuilt.complete is False
    assert bag_reindex.is_indexed(bag)
    with Reader(bag) as reader:
        positions = [deserialize_message(raw, JointState).position[0] for c, _, raw in reader.messages()
                     if c.topic == "/joint_states"]
        assert {c.topic for c in reader.connections} == {t.name for t in TRIAL_TOPICS}
        faults = next(c for c in reader.connections if c.topic == "/faults")
        assert faults.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
    assert positions == [float(i) for i in range(35)]
    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as f:
        summary = make_reader(f).get_summary()  # the standard reader finds the summary again
    assert summary is not None and summary.statistics.message_count == 35
    assert (bag / (mcap_file.name + bag_reindex.UNINDEXED_SUFFIX)).exists()  # the damaged file is kept


def test_a_chunk_cut_off_mid_write_loses_only_that_chunk(tmp_path, typestore):
    bag = _killed_bag(tmp_path, typestore, flushed=30, unflushed=0, cut=300)
    rebuilt = bag_reindex.reindex(bag, typestore)
    assert rebuilt.counts["/joint_states"] == 20 and rebuilt.stopped_at  # the last of three chunks is gone


def test_the_command_leaves_a_good_bag_alone_and_refuses_an_empty_directory(tmp_path, typestore, capsys):
    bag = tmp_path / "good"
    rec = BagRecorder(bag, TRIAL_TOPICS, typestore)
    rec.write("/joint_states", 1, _state(0))
    rec.close()
    before = (bag / "metadata.yaml").read_text()
    assert bag_reindex.main([str(bag)]) == 0 and "nothing to do" in capsys.readouterr().out
    assert (bag / "metadata.yaml").read_text() == before
    empty = tmp_path / "empty"
    empty.mkdir()
    assert bag_reindex.main([str(empty)]) == 1 and "expected one .mcap file" in capsys.readouterr().err


def test_the_command_rebuilds_a_killed_bag(tmp_path, typestore, capsys):
    bag = _killed_bag(tmp_path, typestore, flushed=12, unflushed=3)
    assert bag_reindex.main([str(bag)]) == 0
    out = capsys.readouterr().out
    assert "rebuilt" in out and "/joint_states 12" in out and "incomplete record" in out
    shutil.rmtree(bag)


def test_trial_report_says_what_to_run_on_an_unindexed_bag(tmp_path, typestore, capsys):
    bag = _killed_bag(tmp_path, typestore, flushed=5, unflushed=0)
    assert trial_report.main([str(bag)]) == 1
    assert f"trial_reindex {bag}" in capsys.readouterr().err
