"""The Go1's URDF, generated from the one MJCF (impaired_loco/assets/go1.xml), so the two cannot drift.

`python -m impaired_loco.urdf` prints it; `--write` rewrites impaired_loco/assets/go1.urdf, the copy RViz,
Foxglove and robot_state_publisher read (a test keeps it equal to the generator's output).

What is carried over from the compiled model: every body as a link (mass, centre of mass, full inertia tensor in
the link frame), every hinge as a revolute joint (origin, axis, position limits, the motor's torque limit, damping,
friction), the primitive collision geoms as visuals and collisions (a capsule becomes a cylinder and two spheres:
URDF has no capsule), and fixed frames for the feet and the IMU. The free joint becomes the root link `base_link`
(no inertia, as KDL wants) with `trunk` fixed to it: REP-105's odom -> base_link is the trunk pose.
"""

from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from impaired_loco import robot_spec as spec
from impaired_loco.attitude import quat_to_rpy
from impaired_loco.model import ASSET_DIR, ROBOT_XML

URDF_PATH: Path = ASSET_DIR / "go1.urdf"
ROBOT_NAME: str = "go1"
BASE_LINK: str = "base_link"
IMU_LINK: str = "imu"  # the frame_id of /imu/data
_GEOM_COLOR = "0.15 0.15 0.15 1"


def _fmt(values) -> str:
    # Rounded to 1e-9 so that the file is stable across platforms, and -0 printed as 0.
    return " ".join(f"{round(float(v), 9) + 0.0:.9g}" for v in values)


def _origin(parent: ET.Element, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(pos), rpy=_fmt(quat_to_rpy(np.asarray(quat, dtype=float))))


def _geometry_elements(model: mujoco.MjModel, g: int) -> list[tuple[ET.Element, np.ndarray, np.ndarray]]:
    """(geometry, pos, quat) pieces of geom `g` in its body's frame."""
    size, pos, quat = model.geom_size[g], model.geom_pos[g], model.geom_quat[g]
    kind = model.geom_type[g]
    pieces = []
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        pieces.append((ET.Element("box", size=_fmt(2.0 * size)), pos, quat))
    elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        pieces.append((ET.Element("sphere", radius=_fmt([size[0]])), pos, quat))
    elif kind in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
        radius, half = size[0], size[1]
        pieces.append((ET.Element("cylinder", radius=_fmt([radius]), length=_fmt([2.0 * half])), pos, quat))
        if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            rot = np.empty(9)
            mujoco.mju_quat2Mat(rot, quat)
            axis = rot.reshape(3, 3)[:, 2]
            for end in (-1.0, 1.0):
                pieces.append((ET.Element("sphere", radius=_fmt([radius])), pos + end * half * axis, quat))
    return pieces


def _link(robot: ET.Element, model: mujoco.MjModel, body: int) -> None:
    link = ET.SubElement(robot, "link", name=model.body(body).name)
    inertial = ET.SubElement(link, "inertial")
    _origin(inertial, model.body_ipos[body])
    ET.SubElement(inertial, "mass", value=_fmt([model.body_mass[body]]))
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, model.body_iquat[body])
    r = rot.reshape(3, 3)
    full = r @ np.diag(model.body_inertia[body]) @ r.T  # principal axes -> link frame
    ET.SubElement(inertial, "inertia", ixx=_fmt([full[0, 0]]), ixy=_fmt([full[0, 1]]), ixz=_fmt([full[0, 2]]),
                  iyy=_fmt([full[1, 1]]), iyz=_fmt([full[1, 2]]), izz=_fmt([full[2, 2]]))
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body:
            continue
        for geometry, pos, quat in _geometry_elements(model, g):
            for tag in ("visual", "collision"):
                element = ET.SubElement(link, tag)
                _origin(element, pos, quat)
                ET.SubElement(element, "geometry").append(geometry)
                if tag == "visual":
                    ET.SubElement(ET.SubElement(element, "material", name="dark"), "color", rgba=_GEOM_COLOR)


def _fixed(robot: ET.Element, name: str, parent: str, child: str, pos) -> None:
    ET.SubElement(robot, "link", name=child)
    joint = ET.SubElement(robot, "joint", name=name, type="fixed")
    _origin(joint, pos)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)


def generate(model: mujoco.MjModel | None = None) -> str:
    """The URDF text of the Go1 model (robot only, no floor)."""
    model = model or mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    trunk = model.body(spec.TRUNK_BODY).id
    motor_of_joint = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)}
    robot = ET.Element("robot", name=ROBOT_NAME)
    ET.SubElement(robot, "link", name=BASE_LINK)
    for body in range(1, model.nbody):
        _link(robot, model, body)
    root = ET.SubElement(robot, "joint", name="base_to_trunk", type="fixed")
    _origin(root, (0.0, 0.0, 0.0))
    ET.SubElement(root, "parent", link=BASE_LINK)
    ET.SubElement(root, "child", link=spec.TRUNK_BODY)
    for body in range(1, model.nbody):
        if body == trunk:
            continue
        (j,) = range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body])
        joint = ET.SubElement(robot, "joint", name=model.joint(j).name, type="revolute")
        _origin(joint, model.body_pos[body], model.body_quat[body])
        ET.SubElement(joint, "parent", link=model.body(int(model.body_parentid[body])).name)
        ET.SubElement(joint, "child", link=model.body(body).name)
        ET.SubElement(joint, "axis", xyz=_fmt(model.jnt_axis[j]))
        index = spec.JOINT_NAMES.index(model.joint(j).name)
        a = motor_of_joint[j]
        effort = max(abs(model.actuator_forcerange[a][0]), abs(model.actuator_forcerange[a][1]))
        if not model.actuator_forcelimited[a]:
            effort = spec.TORQUE_LIMIT[index]
        low, high = model.jnt_range[j]
        ET.SubElement(joint, "limit", lower=_fmt([low]), upper=_fmt([high]), effort=_fmt([effort]),
                      velocity=_fmt([spec.VELOCITY_LIMIT[index]]))
        dof = model.jnt_dofadr[j]
        ET.SubElement(joint, "dynamics", damping=_fmt([model.dof_damping[dof]]),
                      friction=_fmt([model.dof_frictionloss[dof]]))
    for foot in spec.FOOT_NAMES:
        site = model.site(foot)
        _fixed(robot, f"{foot}_fixed", model.body(int(site.bodyid[0])).name, foot, site.pos)
    imu = model.site(spec.IMU_SITE)
    _fixed(robot, "imu_fixed", model.body(int(imu.bodyid[0])).name, IMU_LINK, imu.pos)
    ET.indent(robot, space="  ")
    # No double hyphen inside an XML comment: it is not well-formed.
    header = ("<?xml version=\"1.0\"?>\n<!-- Generated from impaired_loco/assets/go1.xml by impaired_loco/urdf.py "
              "(python -m impaired_loco.urdf, write option); do not edit by hand. -->\n")
    return header + ET.tostring(robot, encoding="unicode") + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m impaired_loco.urdf", description=__doc__.split("\n\n")[0])
    parser.add_argument("--write", action="store_true", help=f"rewrite {URDF_PATH} instead of printing")
    args = parser.parse_args(argv)
    text = generate()
    if args.write:
        URDF_PATH.write_text(text)
        print(f"wrote {URDF_PATH}")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
