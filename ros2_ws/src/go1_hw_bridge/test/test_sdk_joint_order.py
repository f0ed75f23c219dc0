"""The robot's joint order checked against the SDK itself, not against the project's tables.

The Go1 SDK binding has no motor-index constants, but its own `Safety.PositionProtect` names the motor it finds
out of range: "FR 0" ... for a hip, "leg <n> thigh" / "leg <n> calf" otherwise (quadruped.h, facts
go1_lowlevel_udp.md 1.5). Putting one motor index at a time out of range and reading what the SDK prints gives
the SDK's name of every index; robot_spec's name at that index must be the same joint. The UDP transport then
puts robot joint i in the SDK's motor slot i, both ways.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from impaired_loco import robot_spec as spec

sdk = pytest.importorskip("unitree_legged_sdk.robot_interface")
N = spec.NUM_JOINTS
TYPE_OF_SUFFIX = {"0": "hip", "thigh": "thigh", "calf": "calf"}


def sdk_name_of(index: int, capfd) -> tuple[str, str]:
    """(leg label, joint type) the SDK prints for motor `index` out of range; leg as printed (name or number)."""
    safety = sdk.Safety(sdk.LeggedType.Go1)
    cmd, state = sdk.LowCmd(), sdk.LowState()
    for j in range(N):
        state.motorState[j].q = float(spec.DEFAULT_JOINT_POS[j])
    state.motorState[index].q = 10.0  # beyond every joint's SDK limit
    capfd.readouterr()
    assert safety.PositionProtect(cmd, state, 0.087) == -1
    text = capfd.readouterr().out
    hip = re.search(r"\b(FR|FL|RR|RL) 0\b", text)
    if hip:
        return hip.group(1), "hip"
    other = re.search(r"leg (\d) (thigh|calf)", text)
    assert other, f"the SDK printed {text!r} for motor {index}"
    return other.group(1), other.group(2)


def test_robot_order_is_the_sdk_motor_order(capfd):
    names = [sdk_name_of(i, capfd) for i in range(N)]
    # Leg numbers of the thigh/calf lines are the SDK's leg indices; its hip lines name those legs.
    leg_name = {}
    for i, (leg, kind) in enumerate(names):
        if kind == "hip":
            leg_name[str(i // 3)] = leg
    assert sorted(leg_name.values()) == sorted(spec.LEGS)
    sdk_joints = [f"{leg_name.get(leg, leg)}_{kind}" for leg, kind in names]
    # A leg whose hips the SDK names by index must also own that index's thigh and calf.
    for i, (leg, kind) in enumerate(names):
        if kind != "hip":
            assert leg == str(i // 3), f"SDK motor {i} is leg {leg} {kind}"
    assert sdk_joints == list(spec.JOINT_SHORT_NAMES)


def test_the_udp_transport_maps_joint_i_to_sdk_slot_i(udp_ports):
    from go1_hw_bridge.signals import JointTargets
    from go1_hw_bridge.transport_udp import SdkUdpTransport, UdpConfig

    robot_port, local_port = udp_ports
    transport = SdkUdpTransport(UdpConfig(robot_ip="127.0.0.1", robot_port=robot_port, local_port=local_port))
    try:
        marks = np.arange(N, dtype=np.float64) * 0.01 + 0.5
        transport.send(JointTargets(marks, np.zeros(N), marks * 10.0, np.zeros(N), np.zeros(N)))
        cmd = transport._cmd  # the SDK's own LowCmd object, as SetSend packs it
        assert [round(cmd.motorCmd[i].q, 4) for i in range(N)] == [round(m, 4) for m in marks]
        assert [round(cmd.motorCmd[i].Kp, 3) for i in range(N)] == [round(m * 10.0, 3) for m in marks]
    finally:
        transport.close()
