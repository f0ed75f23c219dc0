"""The demo, run as a user runs it (with a fault), and every line of its summary checked against its own bag.

The bag is read here with the standard MCAP tooling (mcap + mcap-ros2-support, the decoder Foxglove-style tools
use), not with trial_report's reader, so the check does not share the code it checks.
"""

from __future__ import annotations

import collections
import re
from pathlib import Path

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages

from impaired_loco import robot_spec as spec
from impaired_loco.attitude import tilt
from impaired_loco.policy_bundle import POLICIES_DIR
from impaired_loco_bringup import demo

pytestmark = pytest.mark.integration



def read_bag(bag: Path) -> dict[str, list[tuple[float, object]]]:
    """Topic -> [(s from the first message of the bag, message)]."""
    (mcap_file,) = bag.glob("*.mcap")
    raw = [(m.log_time_ns, m.channel.topic, m.ros_msg) for m in read_ros2_messages(str(mcap_file))]
    t0 = min(t for t, _, _ in raw)
    out: dict[str, list] = collections.defaultdict(list)
    for t, topic, msg in raw:
        out[topic].append(((t - t0) * 1e-9, msg))
    return out


def summary_lines(text: str) -> dict[str, str]:
    """The demo summary's label -> value, e.g. 'fell' -> 'no'."""
    block = text[text.index("demo summary"):]
    lines = {}
    for line in block.splitlines()[1:]:
        match = re.match(r"^  (\S.*?)\s{2,}(\S.*)$", line)
        if match:
            lines[match.group(1)] = match.group(2)
    return lines


def close(printed: str, value: float, tol: float = 0.051) -> bool:
    """A number printed with one decimal (two for `tol` 0.006) agrees with `value` up to its rounding."""
    return abs(float(printed) - value) <= tol


@pytest.mark.skipif(not (POLICIES_DIR / "go1_fault_aware").is_dir(), reason="needs the trained bundle")
def test_the_demo_summary_is_true_for_its_bag(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    code = demo.main(["--duration", "8", "--fault-after", "3", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0, out
    lines = summary_lines(out)
    bag = Path(lines["bag"])
    assert bag.is_dir() and Path(lines["plot"]).is_file()
    data = read_bag(bag)

    odom = data["/odom"]
    t = np.array([s for s, _ in odom])
    pos = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for _, m in odom])
    quat = np.array([[m.pose.pose.orientation.w, m.pose.pose.orientation.x, m.pose.pose.orientation.y,
                      m.pose.pose.orientation.z] for _, m in odom])
    duration = max(s for msgs in data.values() for s, _ in msgs)
    # One clock with the live log: s from the first walking command, the bag's first /cmd_vel.
    origin = data["/cmd_vel"][0][0]
    clock = re.search(r"times in s from the first walking command, as the log's t; the (\S+) s recording and its "
                      r"plot begin (\S+) s before it", out)
    assert clock and close(clock.group(1), duration) and close(clock.group(2), origin), out

    # The bag opens with the robot in 3D: the URDF, the fixed frames and the moving ones.
    assert "<robot name=\"go1\">" in data["/robot_description"][0][1].data
    assert {t.child_frame_id for t in data["/tf_static"][0][1].transforms} >= set(spec.FOOT_NAMES)
    assert any(t.child_frame_id == "base_link" for _, m in data["/tf"] for t in m.transforms)

    # Start: the sim starts the robot lying, as a Go1 powers up; the summary says when it was first up.
    assert pos[0, 2] < spec.FALL_HEIGHT
    # Down, as the report defines a fall: the trunk below the fall height or tilted beyond the fall tilt (a robot
    # that tips over crosses the tilt a few hundred milliseconds before its trunk is low).
    up = (pos[:, 2] >= spec.FALL_HEIGHT) & (tilt(quat) <= spec.FALL_TILT)
    first_up = t[np.argmax(up)]
    start = re.fullmatch(r"lying on the floor; up (\S+) s before the first command", lines["start"])
    assert start and close(start.group(1), origin - first_up)

    # Fell: once up, did the robot ever go down? (The trained policy keeps walking.)
    dropped = np.flatnonzero(up[:-1] & ~up[1:]) + 1
    if dropped.size:
        fell = re.search(r"first at (\S+) s", lines["fell"])
        assert lines["fell"].startswith("YES") and fell and close(fell.group(1), t[dropped[0]] - origin)
    else:
        assert lines["fell"] == "no"

    path = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1).sum()
    assert close(lines["distance walked"].split()[0], path, 0.006)
    assert path > 0.5, "the demo walks (a loaded machine can starve it into damping: the summary must say so)"

    # The fault line: onset from /faults, on the bag's clock.
    first = next(m for _, m in data["/faults"] if any(m.mode))
    index = int(np.flatnonzero(list(first.mode))[0])  # uint8[] decodes as bytes
    joint, stamp = spec.JOINT_SHORT_NAMES[index], first.onset[index]
    t0_ns = min(m.log_time_ns for m in read_ros2_messages(str(next(bag.glob("*.mcap")))))
    onset = (stamp.sec * 1_000_000_000 + stamp.nanosec - t0_ns) * 1e-9
    fault = re.search(rf"^  {joint} zero_torque at (\S+) s: RMSE before", out, flags=re.MULTILINE)
    assert fault and close(fault.group(1), onset - origin)
    # The live log's injection line on the same clock: both one-decimal roundings of the onset from the first
    # command, the log's from the demo's first publish, the summary's from the recorder's receipt of it (0.1 s
    # allowed for that on a loaded machine).
    live = re.search(rf"^demo: t=\s*(\S+) s inject {joint} zero_torque", out, flags=re.MULTILINE)
    assert live and abs(float(live.group(1)) - float(fault.group(1))) <= 0.2, out

    # The estimator line: the most frequent /joint_status label after the onset, and its share.
    after = [m.impaired_joint or "normal" for s, m in data["/joint_status"] if s >= onset]
    label, count = collections.Counter(after).most_common(1)[0]
    verdict = "correct" if label == joint else f"wrong, the fault is {joint}"
    share = 100 * count / len(after)
    # And how soon it was first right (trial_report's latency: first correct estimate after the onset).
    first_right = next((s for s, m in data["/joint_status"] if s >= onset and m.impaired_joint == joint), None)
    latency = "" if first_right is None else r", first right (\S+) s after the onset"
    said = re.fullmatch(rf"{label} \({share:.0f} % of the time after the onset{latency}; {re.escape(verdict)}\)",
                        lines["estimator says"])
    assert said, lines["estimator says"]
    if first_right is not None:
        assert close(said.group(1), first_right - onset, 0.006)
