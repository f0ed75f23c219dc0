"""The environment `make setup` builds: the colcon workspace, its interfaces and the core package.

Runs inside `scripts/env.sh` (the Makefile sources it): the venv plus the ros2_ws overlay. No network, no
ROS graph: messages are built and serialized in-process.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
from pathlib import Path

import ament_index_python
import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
# Every package of the workspace, read from the tree: one added or split off is checked without an edit here.
ROS_PACKAGES = sorted(p.parent.name for p in SRC.glob("*/package.xml"))
PYTHON_PACKAGES = sorted(p.parent.name for p in SRC.glob("*/setup.py"))


def test_the_workspace_has_its_packages():
    """The split of issue 26: the control loop, driving, recording and bring-up are packages of their own."""
    assert {"impaired_loco_interfaces", "impaired_loco_ros", "impaired_loco_controller", "impaired_loco_teleop",
            "impaired_loco_recording", "impaired_loco_bringup", "go1_sim_bridge", "go1_hw_bridge"} <= set(ROS_PACKAGES)


def test_core_package_imports_without_rclpy():
    import impaired_loco.robot_spec as spec

    assert spec.NUM_JOINTS == 12
    assert spec.JOINT_SHORT_NAMES[:3] == ("FR_hip", "FR_thigh", "FR_calf")


def test_core_package_ships_its_model():
    from importlib.resources import files

    assets = files("impaired_loco") / "assets"
    assert (assets / "go1.xml").is_file()
    assert (assets / "scene.xml").is_file()


@pytest.mark.parametrize("package", ROS_PACKAGES)
def test_ros_package_is_in_the_overlay(package):
    prefix = Path(ament_index_python.get_package_prefix(package))
    assert prefix == ROOT / "ros2_ws" / "install" / package
    share = Path(ament_index_python.get_package_share_directory(package))
    assert (share / "package.xml").is_file()


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_console_scripts_are_where_ros2_run_looks(package):
    """`ros2 run <pkg> <exe>` looks in <prefix>/lib/<pkg>; every console script declared must be there."""
    lib = Path(ament_index_python.get_package_prefix(package)) / "lib" / package
    scripts = importlib.metadata.distribution(package).entry_points.select(group="console_scripts")
    for script in scripts:
        exe = lib / script.name
        assert exe.is_file() and os.access(exe, os.X_OK), f"{package}: console script {script.name} not in {lib}"


def test_inject_fault_request_defaults():
    from impaired_loco_interfaces.srv import InjectFault

    request = InjectFault.Request(joint="FL_calf", mode="locked")
    # rosidl cannot give a float a NaN default (its C generator emits `nanl`), so the default is 0.0;
    # callers send NaN explicitly for "hold where it is".
    assert request.lock_position == 0.0
    assert request.duration == 0.0
    request.lock_position = math.nan
    assert math.isnan(request.lock_position)
    response = InjectFault.Response(success=True, message="ok")
    assert len(response.active_faults.mode) == 12


def test_fault_state_layout():
    from impaired_loco_interfaces.msg import FaultState

    msg = FaultState()
    assert (FaultState.NORMAL, FaultState.ZERO_TORQUE, FaultState.LOCKED) == (0, 1, 2)
    assert len(msg.mode) == len(msg.lock_position) == len(msg.onset) == len(msg.duration) == 12
    assert msg.onset[0].sec == 0 and msg.onset[0].nanosec == 0


def test_joint_command_arrays_are_12_long():
    from impaired_loco_interfaces.msg import JointCommand

    msg = JointCommand()
    for field in ("q", "dq", "kp", "kd", "tau"):
        assert len(getattr(msg, field)) == 12, field


def test_joint_status_estimate_layout():
    from impaired_loco_interfaces.msg import JointStatusEstimate

    msg = JointStatusEstimate(status=6, impaired_joint="FL_calf", confidence=0.9, latent=[0.1, -0.2])
    assert len(msg.probability) == 13
    assert list(msg.latent) == pytest.approx([0.1, -0.2])


def test_interfaces_serialize_through_the_built_typesupport():
    """Round trip through rclpy's CDR serializer: loads the C typesupport libraries colcon built."""
    from rclpy.serialization import deserialize_message, serialize_message

    from impaired_loco_interfaces.msg import FaultState, JointCommand

    cmd = JointCommand()
    cmd.header.frame_id = "base"
    cmd.q[5] = -1.8
    cmd.kp[:] = [20.0] * 12
    back = deserialize_message(serialize_message(cmd), JointCommand)
    assert back.header.frame_id == "base"
    assert back.q[5] == -1.8
    assert list(back.kp) == [20.0] * 12

    faults = FaultState()
    faults.mode[5] = FaultState.LOCKED
    faults.lock_position[:] = [math.nan] * 12
    faults.lock_position[5] = -1.2
    back = deserialize_message(serialize_message(faults), FaultState)
    assert back.mode[5] == FaultState.LOCKED
    assert back.lock_position[5] == -1.2
    assert math.isnan(back.lock_position[0])
