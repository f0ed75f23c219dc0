"""The bag writer core: a rosbag2 MCAP bag that rclpy, rosbags and the mcap tooling all read back."""

from pathlib import Path

import pytest
import yaml
from ament_index_python import get_package_share_directory
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader

from impaired_loco_interfaces.msg import FootContacts
from impaired_loco_recording.recorder import TRIAL_TOPICS, BagRecorder, build_typestore, default_bag_dir
from impaired_loco_recording.trial_recorder_node import FLUSH_PERIOD
from impaired_loco_ros.qos import TOPIC_QOS
from sensor_msgs.msg import JointState

CONFIG = Path(__file__).resolve().parents[1] / "config"


@pytest.fixture(scope="module")
def typestore():
    return build_typestore(Path(get_package_share_directory("impaired_loco_interfaces")) / "msg")


def test_round_trip(tmp_path, typestore):
    bag = tmp_path / "trial"
    rec = BagRecorder(bag, TRIAL_TOPICS, typestore)
    for i in range(5):
        rec.write("/joint_states", 1_000 + i, serialize_message(JointState(name=["FR_hip_joint"], position=[i * 0.1])))
    rec.write("/foot_contacts", 2_000, serialize_message(FootContacts(contact=[True, False, True, False])))
    counts = rec.close()
    assert counts["/joint_states"] == 5 and counts["/foot_contacts"] == 1 and counts["/odom"] == 0
    assert rec.close() == counts  # closing twice is harmless (signal + finally)
    rec.write("/joint_states", 3_000, b"late")  # after close: ignored, not an error

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap" and meta["message_count"] == 6
    by_topic = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(by_topic) == {t.name for t in TRIAL_TOPICS}
    assert by_topic["/faults"]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"

    with Reader(bag) as reader:
        positions = [
            deserialize_message(raw, JointState).position[0]
            for conn, _, raw in reader.messages()
            if conn.topic == "/joint_states"
        ]
    assert positions == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])

    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == 6
    schema, channel, _, feet = decoded[-1]
    assert schema.name == "impaired_loco_interfaces/msg/FootContacts"
    assert list(feet.contact) == [True, False, True, False]


def test_refuses_an_existing_directory(tmp_path, typestore):
    with pytest.raises(FileExistsError, match="exists"):
        BagRecorder(tmp_path, TRIAL_TOPICS, typestore)


def test_missing_interfaces_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="no .msg files"):
        build_typestore(tmp_path)


def test_default_bag_dir_is_utc_stamped():
    import datetime

    when = datetime.datetime(2026, 12, 13, 22, 15, 30, tzinfo=datetime.timezone.utc)
    assert default_bag_dir(when) == Path("bags/trial_20261213T221530Z")


def test_node_yaml_defaults_equal_the_code():
    recorder = yaml.safe_load((CONFIG / "trial_recorder.yaml").read_text())["trial_recorder"]["ros__parameters"]
    assert recorder == {"output_dir": "", "flush_period": FLUSH_PERIOD}


def test_each_trial_topic_is_recorded_with_the_qos_its_publishers_use():
    """The bag's offered QoS and the recorder's subscriptions come from TRIAL_TOPICS; the nodes publish with
    impaired_loco_ros.qos. A mismatch would leave a topic out of the bag (best effort never reaches reliable)."""
    for topic in TRIAL_TOPICS:
        qos = TOPIC_QOS[topic.name]
        assert (qos.reliability is ReliabilityPolicy.RELIABLE) == topic.reliable, topic.name
        assert (qos.durability is DurabilityPolicy.TRANSIENT_LOCAL) == topic.transient_local, topic.name
        assert qos.depth == topic.depth, topic.name
