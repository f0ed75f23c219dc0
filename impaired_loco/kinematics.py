"""Forward kinematics of a URDF's joint tree: what robot_state_publisher computes, in plain numpy. No ROS.

`JointTree.from_urdf` reads the joints (origin, axis, parent, child) of impaired_loco/assets/go1.urdf (or any
URDF with revolute, continuous, prismatic and fixed joints); `joint_transform` gives a joint's parent -> child
transform at a position, `link_poses` every link's pose in the root frame.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), the URDF convention."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis / np.linalg.norm(axis)
    c, s = math.cos(angle), math.sin(angle)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def matrix_to_quat_wxyz(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z, w >= 0) of a rotation matrix."""
    t = np.trace(r)
    if t > 0.0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = np.array([0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = np.empty(4)
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0.0 else -q


def homogeneous(rotation: np.ndarray, translation) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rotation, translation
    return t


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str  # revolute, continuous, prismatic, fixed
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) parent -> joint frame at zero position
    axis: np.ndarray  # (3,) in the joint frame

    @property
    def moves(self) -> bool:
        return self.kind != "fixed"


@dataclass(frozen=True)
class JointTree:
    root: str
    joints: tuple[Joint, ...]  # parents before children

    @classmethod
    def from_urdf(cls, text: str) -> "JointTree":
        """Raises ValueError for a URDF whose links do not form one tree."""
        robot = ET.fromstring(text)
        joints = []
        for j in robot.findall("joint"):
            origin = j.find("origin")
            xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
            rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
            axis = j.find("axis")
            joints.append(Joint(
                name=j.get("name"), kind=j.get("type"), parent=j.find("parent").get("link"),
                child=j.find("child").get("link"), origin=homogeneous(rpy_matrix(*rpy), xyz),
                axis=np.array([float(v) for v in (axis.get("xyz") if axis is not None else "1 0 0").split()]),
            ))
        links = {link.get("name") for link in robot.findall("link")}
        children = {j.child for j in joints}
        roots = links - children
        if len(roots) != 1 or len(children) != len(joints):
            raise ValueError(f"URDF links do not form one tree (roots: {sorted(roots)})")
        (root,) = roots
        ordered, known, pending = [], {root}, list(joints)
        while pending:
            ready = [j for j in pending if j.parent in known]
            if not ready:
                raise ValueError(f"joints {[j.name for j in pending]} hang off no link of the tree")
            for j in ready:
                ordered.append(j)
                known.add(j.child)
                pending.remove(j)
        return cls(root, tuple(ordered))

    @property
    def links(self) -> tuple[str, ...]:
        return (self.root, *(j.child for j in self.joints))


def joint_transform(joint: Joint, position: float = 0.0) -> np.ndarray:
    """(4, 4) parent -> child of `joint` at `position` (rad or m)."""
    if joint.kind in ("revolute", "continuous"):
        return joint.origin @ homogeneous(axis_angle_matrix(joint.axis, position), np.zeros(3))
    if joint.kind == "prismatic":
        return joint.origin @ homogeneous(np.eye(3), joint.axis / np.linalg.norm(joint.axis) * position)
    return joint.origin


def link_poses(
    tree: JointTree, positions: dict[str, float], root_pose: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """Every link's (4, 4) pose in the frame of `root_pose` (default: the root link's own frame).

    Raises:
        KeyError: naming a moving joint missing from `positions`.
    """
    poses = {tree.root: np.eye(4) if root_pose is None else root_pose}
    for joint in tree.joints:
        q = positions[joint.name] if joint.moves else 0.0
        poses[joint.child] = poses[joint.parent] @ joint_transform(joint, q)
    return poses


def frames(tree: JointTree, positions: dict[str, float], moving: bool) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """(parent, child, translation (3,), quaternion wxyz (4,)) of every moving (or every fixed) joint: the /tf
    (or /tf_static) content robot_state_publisher would send. Moving joints missing from `positions` are left out."""
    out = []
    for joint in tree.joints:
        if joint.moves != moving or (moving and joint.name not in positions):
            continue
        t = joint_transform(joint, positions.get(joint.name, 0.0))
        out.append((joint.parent, joint.child, t[:3, 3].copy(), matrix_to_quat_wxyz(t[:3, :3])))
    return out
