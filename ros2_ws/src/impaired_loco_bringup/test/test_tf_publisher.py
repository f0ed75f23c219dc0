"""tf_publisher with the simulated robot: /robot_description and /tf_static latched, the TF tree complete from odom
to every link, and the feet composed from the published transforms where MuJoCo has them (within 1 mm)."""

from __future__ import annotations

from dataclasses import asdict

import mujoco
import numpy as np
import pytest
import yaml
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from impaired_loco import kinematics
from impaired_loco import robot_spec as spec
from impaired_loco.model import ROBOT_XML
from impaired_loco.urdf import URDF_PATH
from impaired_loco_bringup.graph_client import GraphClient, wait_until
from impaired_loco_bringup.processes import NodeSpec, ProcessGroup, isolated_env, log_tail
from impaired_loco_bringup.tf_publisher_node import TfPublisherConfig
from impaired_loco_ros.qos import LATCHED_QOS, TF_QOS

from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent


def test_yaml_defaults():
    data = yaml.safe_load((PACKAGE / "config" / "tf_publisher.yaml").read_text())
    assert data["tf_publisher"]["ros__parameters"] == asdict(TfPublisherConfig())


def matrix(t) -> np.ndarray:
    r, p = t.transform.rotation, t.transform.translation
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, np.array([r.w, r.x, r.y, r.z]))
    return kinematics.homogeneous(rot.reshape(3, 3), [p.x, p.y, p.z])


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


@pytest.mark.integration
def test_tf_tree_is_complete_and_the_feet_are_where_mujoco_has_them(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    client = GraphClient.on_free_domain("test_tf")
    group = ProcessGroup(env=isolated_env(client.domain_id), log_dir=tmp_path / "logs")
    try:
        tf = client.record(TFMessage, "/tf", TF_QOS)
        static = client.record(TFMessage, "/tf_static", LATCHED_QOS)
        description = client.record(String, "/robot_description", LATCHED_QOS)
        joints = client.record(JointState, "/joint_states")
        odom = client.record(Odometry, "/odom")
        group.start(NodeSpec("go1_sim_bridge", "sim_bridge_node", "sim_bridge.yaml"))
        group.start(NodeSpec("impaired_loco_bringup", "tf_publisher", "tf_publisher.yaml"))
        logs = lambda: "\n".join(log_tail(r, 20) for r in group.running)  # noqa: E731
        assert wait_until(lambda: static.latest() and description.latest() and len(tf.snapshot()) > 100, 60.0), logs()
        assert description.latest().data == URDF_PATH.read_text()

        tree = kinematics.JointTree.from_urdf(URDF_PATH.read_text())
        edges = {(t.header.frame_id, t.child_frame_id) for t in static.latest().transforms}
        edges |= {(t.header.frame_id, t.child_frame_id) for _, m in tf.snapshot() for t in m.transforms}
        reachable, frontier = {"odom"}, ["odom"]
        while frontier:
            parent = frontier.pop()
            for p, c in edges:
                if p == parent and c not in reachable:
                    reachable.add(c)
                    frontier.append(c)
        assert reachable == {"odom", *tree.links}, f"missing: {set(tree.links) - reachable}"

        # One /tf message: its joint frames carry the stamp of one /joint_states message, its odom frame one of /odom.
        # Waited for, not read once: this process's own /joint_states subscription can match the bridge late (a
        # clean-clone run found 100 /tf messages and none whose stamp it had recorded).
        def matched() -> int:
            stamps = {stamp_ns(m.header) for _, m in joints.snapshot()}
            return sum(1 for _, m in tf.snapshot() for t in m.transforms
                       if t.child_frame_id == "FR_calf" and stamp_ns(t.header) in stamps)

        assert wait_until(lambda: matched() >= 20, 30.0), (
            f"{matched()} /tf messages carry the stamp of one of the {len(joints.snapshot())} /joint_states recorded")
        model = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
        data = mujoco.MjData(model)
        qadr = [model.joint(n).qposadr[0] for n in spec.JOINT_NAMES]
        fixed = {t.child_frame_id: matrix(t) for t in static.latest().transforms}
        checked = in_odom = 0
        states = {stamp_ns(m.header): m for _, m in joints.snapshot()}
        poses = {stamp_ns(m.header): m for _, m in odom.snapshot()}
        # Every /tf message is a candidate: on a loaded machine this process drops some best-effort state messages.
        for _, message in tf.snapshot():
            if checked >= 20:
                break
            by_child = {t.child_frame_id: t for t in message.transforms}
            if "base_link" not in by_child or "FR_calf" not in by_child:
                continue
            state = states.get(stamp_ns(by_child["FR_calf"].header))
            if state is None:
                continue
            # Without the matching /odom (this process drops some on a loaded machine) the legs are checked in the
            # trunk's frame; with it, in odom, through the published odom -> base_link.
            pose = poses.get(stamp_ns(by_child["base_link"].header))
            frames = {**fixed, **{c: matrix(t) for c, t in by_child.items()}}
            world = {"odom": np.eye(4)} if pose is not None else {"base_link": np.eye(4)}
            parent_of = dict((c, p) for p, c in edges)

            def pose_of(link: str) -> np.ndarray:
                if link not in world:
                    world[link] = pose_of(parent_of[link]) @ frames[link]
                return world[link]

            if pose is not None:
                p, o = pose.pose.pose.position, pose.pose.pose.orientation
                data.qpos[:7] = [p.x, p.y, p.z, o.w, o.x, o.y, o.z]
                in_odom += 1
            else:
                data.qpos[:7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
            data.qpos[qadr] = [dict(zip(state.name, state.position))[n] for n in spec.JOINT_NAMES]
            mujoco.mj_kinematics(model, data)
            for foot in spec.FOOT_NAMES:
                error = np.linalg.norm(pose_of(foot)[:3, 3] - data.site(foot).xpos)
                assert error < 1e-3, f"{foot} is {error * 1e3:.2f} mm off"
            checked += 1
        assert checked > 0, "no /tf message matched a recorded /joint_states stamp"
    finally:
        client.close()
        group.stop()
