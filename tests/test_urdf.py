"""The URDF agrees with the one MJCF: the committed file is the generator's output, and joints, limits, masses and
link frames (forward kinematics at random poses) match the compiled MuJoCo model."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from impaired_loco import kinematics
from impaired_loco import robot_spec as spec
from impaired_loco import urdf
from impaired_loco.model import ROBOT_XML

MODEL = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
TEXT = urdf.URDF_PATH.read_text()
ROBOT = ET.fromstring(TEXT)


def test_the_committed_urdf_is_generated_from_the_mjcf():
    assert TEXT == urdf.generate(), "impaired_loco/assets/go1.urdf is stale: python -m impaired_loco.urdf --write"


def test_joints_and_limits_match():
    joints = {j.get("name"): j for j in ROBOT.findall("joint") if j.get("type") == "revolute"}
    assert sorted(joints) == sorted(spec.JOINT_NAMES)
    for i, name in enumerate(spec.JOINT_NAMES):
        limit = joints[name].find("limit")
        low, high = MODEL.joint(name).range
        assert (float(limit.get("lower")), float(limit.get("upper"))) == pytest.approx((low, high))
        assert float(limit.get("effort")) == pytest.approx(spec.TORQUE_LIMIT[i])
        assert float(limit.get("velocity")) == pytest.approx(spec.VELOCITY_LIMIT[i])
        np.testing.assert_allclose([float(v) for v in joints[name].find("axis").get("xyz").split()],
                                   MODEL.joint(name).axis)


def test_masses_and_inertias_match():
    masses = {link.get("name"): float(link.find("inertial/mass").get("value"))
              for link in ROBOT.findall("link") if link.find("inertial") is not None}
    assert sum(masses.values()) == pytest.approx(spec.TOTAL_MASS, abs=1e-3)
    for body in range(1, MODEL.nbody):
        assert masses[MODEL.body(body).name] == pytest.approx(MODEL.body_mass[body])
    for body in range(1, MODEL.nbody):
        i = ROBOT.find(f"link[@name='{MODEL.body(body).name}']/inertial/inertia")
        xx, yy, zz, xy, xz, yz = (float(i.get(k)) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"))
        tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        # Same tensor: the same principal moments (eigenvalues) as the MJCF's diaginertia.
        np.testing.assert_allclose(np.linalg.eigvalsh(tensor), np.sort(MODEL.body_inertia[body]), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_link_and_foot_frames_match_mujoco(seed):
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(MODEL)
    q = rng.uniform(spec.POSITION_LOWER, spec.POSITION_UPPER)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    data.qpos[:7] = [*rng.uniform(-1, 1, 3), *quat]
    qadr = [MODEL.joint(n).qposadr[0] for n in spec.JOINT_NAMES]
    data.qpos[qadr] = q
    mujoco.mj_kinematics(MODEL, data)
    tree = kinematics.JointTree.from_urdf(TEXT)
    root = kinematics.homogeneous(data.xmat[MODEL.body("trunk").id].reshape(3, 3), data.xpos[MODEL.body("trunk").id])
    poses = kinematics.link_poses(tree, dict(zip(spec.JOINT_NAMES, q)), root)
    for body in range(1, MODEL.nbody):
        name = MODEL.body(body).name
        np.testing.assert_allclose(poses[name][:3, 3], data.xpos[body], atol=1e-9)
        np.testing.assert_allclose(poses[name][:3, :3], data.xmat[body].reshape(3, 3), atol=1e-9)
    for foot in spec.FOOT_NAMES:
        assert np.linalg.norm(poses[foot][:3, 3] - data.site(foot).xpos) < 1e-3


def test_the_tree_has_every_frame_the_stack_names():
    tree = kinematics.JointTree.from_urdf(TEXT)
    assert tree.root == urdf.BASE_LINK
    assert set(tree.links) >= {urdf.IMU_LINK, *spec.FOOT_NAMES, spec.TRUNK_BODY}


def test_quaternion_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[0] >= 0 else -q
        r = np.empty(9)
        mujoco.mju_quat2Mat(r, q)
        np.testing.assert_allclose(kinematics.matrix_to_quat_wxyz(r.reshape(3, 3)), q, atol=1e-9)
