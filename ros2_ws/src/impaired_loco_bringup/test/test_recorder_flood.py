"""A recorder that falls behind: every message a flood sends is in the bag or counted as missed, and reported."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ament_index_python import get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader

from impaired_loco_recording import trial_report
from impaired_loco_bringup.processes import NodeSpec, ProcessGroup, isolated_env
from impaired_loco_recording.recorder import (
    TRIAL_TOPICS,
    BagRecorder,
    SequenceGaps,
    build_typestore,
    read_dropped,
    valid_sequence,
)

FLOOD_HZ = 5000.0
FLOOD_S = 3.0
STALL_S = 0.5  # the recorder is stopped (SIGSTOP) this long in the middle of the flood


@pytest.fixture(scope="module")
def typestore():
    return build_typestore(Path(get_package_share_directory("impaired_loco_interfaces")) / "msg")


@settings(max_examples=200, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=300), st.integers(min_value=1, max_value=10_000))
def test_one_publisher_every_missing_number_is_counted(received, first):
    """Numbers first, first+1, ... with some not received: the count is exactly what was not received after the
    first one received (the recorder may start after the publisher)."""
    numbers = [first + i for i, got in enumerate(received) if got]
    gaps = SequenceGaps()
    for n in numbers:
        gaps.observe(n)
    expected = numbers[-1] - numbers[0] + 1 - len(numbers) if numbers else 0
    assert gaps.missed == expected


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2), st.booleans()), min_size=1, max_size=300))
def test_publishers_interleaved_apart_are_counted_per_stream(events):
    """Three publishers whose numbers never cross (1.., 100_000.., 200_000..), interleaved in any order. (A
    publisher on the graph that has not been heard from yet takes the next gap of another for its first number:
    that one gap is not counted; SequenceGaps says so.)"""
    next_number = [1, 100_000, 200_000]
    seen: list[list[int]] = [[], [], []]
    heard: set[int] = set()  # publishers on the graph, each heard from by its first message
    gaps = SequenceGaps()
    for publisher, received in events:
        n = next_number[publisher]
        next_number[publisher] += 1
        if received:
            heard.add(publisher)
            gaps.observe(n, lambda: len(heard))
            seen[publisher].append(n)
    expected = sum(s[-1] - s[0] + 1 - len(s) for s in seen if s)
    assert gaps.missed == expected


def test_a_publisher_that_restarts_is_a_new_stream_not_a_gap():
    gaps = SequenceGaps()
    for n in range(1, 301):  # teleop publishes 300 commands and exits; a new one starts at 1
        gaps.observe(n, lambda: 1)
    for n in [*range(1, 400), 450]:  # past the old one's numbers too; then 50 missed
        gaps.observe(n, lambda: 1)
    assert gaps.missed == 50


def test_numbers_a_middleware_does_not_give_are_ignored():
    assert not valid_sequence(0) and not valid_sequence(2**64 - 1) and not valid_sequence(None)
    assert valid_sequence(1)


def test_what_was_missed_is_in_the_bag_metadata_and_the_report(tmp_path, typestore):
    from nav_msgs.msg import Odometry

    bag = tmp_path / "trial"
    recorder = BagRecorder(bag, TRIAL_TOPICS, typestore)
    for i in range(100):
        odom = Odometry()
        odom.pose.pose.position.z = 0.3
        odom.pose.pose.orientation.w = 1.0
        recorder.write("/odom", 1_000_000 * (i + 1), serialize_message(odom), sequence=i + 1)
    for n in (1, 2, 3, 50, 51, 200):  # /cmd_vel numbers 4-49, 52-199 never arrived
        recorder.write("/cmd_vel", 1_000_000 * n, serialize_message(Twist()), sequence=n)
    recorder.close()
    assert recorder.dropped == {"/cmd_vel": 46 + 148}
    assert read_dropped(bag) == {"/cmd_vel": 194}
    summary = trial_report.report(bag, tmp_path / "plot.png")
    assert summary["recorder_dropped"] == {"/cmd_vel": 194}
    assert "the recorder missed 194 messages, not in the bag: /cmd_vel 194" in trial_report.format_summary(summary)


def test_a_bag_that_missed_nothing_says_so(tmp_path, typestore):
    bag = tmp_path / "trial"
    recorder = BagRecorder(bag, TRIAL_TOPICS, typestore)
    for n in range(1, 11):
        recorder.write("/cmd_vel", n, serialize_message(Twist()), sequence=n)
    recorder.close()
    assert recorder.dropped == {} and read_dropped(bag) == {}


# The benchmark's sender: numbered Twists at a steady rate once the recorder subscribes, "flooding" when it starts.
FLOOD_SENDER = Path(__file__).resolve().parents[4] / "benchmarks" / "recorder_flood_bench.py"


def _wait_for(path: Path, text: str, proc: subprocess.Popen, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while text not in path.read_text():
        assert proc.poll() is None, path.read_text()
        assert time.monotonic() < deadline, f"no {text!r} in {path} after {timeout} s"
        time.sleep(0.02)


def test_a_5khz_flood_with_a_stalled_recorder_is_counted_and_reported(tmp_path):
    """The recorder stops for 0.5 s in a 5 kHz /cmd_vel flood (as a loaded machine stalls it): the messages its
    publisher could no longer hold are gone, and the recorder says how many, at close and in the bag."""
    bag = tmp_path / "bag"
    env = isolated_env()
    env["PYTHONUNBUFFERED"] = "1"
    with ProcessGroup(env=env, log_dir=tmp_path) as group:
        recorder = group.start(NodeSpec("impaired_loco_recording", "trial_recorder", "trial_recorder.yaml",
                                        {"output_dir": str(bag)}))
        _wait_for(recorder.log_path, "recording", recorder.process, 60)
        sender = group.start([sys.executable, str(FLOOD_SENDER), "--role", "sender", "--topic", "/cmd_vel",
                              "--rate", str(FLOOD_HZ), "--seconds", str(FLOOD_S)], "sender")
        _wait_for(sender.log_path, "flooding", sender.process, 60)
        time.sleep(FLOOD_S / 3)
        os.kill(recorder.process.pid, signal.SIGSTOP)
        time.sleep(STALL_S)
        os.kill(recorder.process.pid, signal.SIGCONT)
        sender.process.wait(timeout=FLOOD_S * 5 + 30)
        sent = json.loads(sender.log_path.read_text().strip().splitlines()[-1])["sent"]
        codes = group.stop(["trial_recorder"])
    log = recorder.log_path.read_text()
    assert codes["trial_recorder"] == 0, log
    with Reader(bag) as reader:
        wanted = [c for c in reader.connections if c.topic == "/cmd_vel"]
        numbers = np.array([deserialize_message(raw, Twist).linear.x for _, _, raw in reader.messages(wanted)])
    dropped = read_dropped(bag).get("/cmd_vel", 0)
    assert dropped > 0, "a 0.5 s stall in a 5 kHz flood loses what the publisher's 10-deep queue cannot hold"
    assert len(numbers) == len(np.unique(numbers)) and len(numbers) + dropped == sent
    closing = next(line for line in log.splitlines() if "bag closed" in line)
    assert f"missed {dropped} (/cmd_vel {dropped})" in closing
    assert "missed messages" in log  # said while recording too, not only at the end
    # ... and on /diagnostics, which the bag holds too: the last status of the recorder says how many so far.
    with Reader(bag) as reader:
        wanted = [c for c in reader.connections if c.topic == "/diagnostics"]
        statuses = [s for _, _, raw in reader.messages(wanted)
                    for s in deserialize_message(raw, DiagnosticArray).status if s.name == "trial_recorder: bag"]
    assert statuses and statuses[-1].level == DiagnosticStatus.WARN
    values = {kv.key: int(kv.value) for kv in statuses[-1].values}
    assert 0 < values["missed /cmd_vel"] <= dropped and values["missed"] == values["missed /cmd_vel"]
