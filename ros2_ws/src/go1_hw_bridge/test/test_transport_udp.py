"""Transport udp (the official SDK binding) against a raw socket playing the robot: good, dropped, delayed,
corrupted, truncated, oversized and NaN-carrying LowStates, and what goes out on the wire."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from impaired_loco import robot_spec as spec

from go1_hw_bridge import go1_protocol as p
from impaired_loco.plausibility import StateGate

from go1_hw_bridge.errors import (
    BadCrcError,
    ConfigError,
    FrozenStateError,
    StaleStateError,
    StateLossError,
    TickJumpError,
    TransportOpenError,
    WrongLevelError,
)
from go1_hw_bridge.signals import JointTargets
from go1_hw_bridge.transport_udp import TICK_RESYNC, SdkUdpTransport, UdpConfig

pytest.importorskip("unitree_legged_sdk.robot_interface")
N = spec.NUM_JOINTS


def low_state(tick: int, q0: float = 0.3) -> p.LowStateFields:
    q = np.zeros(20)
    q[:N] = spec.DEFAULT_JOINT_POS
    q[0] = q0
    return p.LowStateFields(
        motor_mode=np.full(20, p.MODE_SERVO, dtype=np.uint8), q=q, dq=np.full(20, 0.5), ddq=np.zeros(20),
        tau_est=np.full(20, 1.5), temperature=np.full(20, 33, dtype=np.int8), quaternion=np.array([1.0, 0, 0, 0]),
        gyroscope=np.array([0.1, 0.2, 0.3]), accelerometer=np.array([0.0, 0.0, 9.81]), rpy=np.zeros(3),
        foot_force=np.array([10.0, 20.0, 0.0, 40.0]), foot_force_est=np.zeros(4), tick=tick,
    )


class FakeRobot:
    """The robot's socket at robot_port; sends whatever the test hands it to the bridge's local port."""

    def __init__(self, robot_port: int, local_port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", robot_port))
        self.sock.settimeout(1.0)
        self.peer = ("127.0.0.1", local_port)

    def send(self, packet: bytes) -> None:
        self.sock.sendto(packet, self.peer)
        time.sleep(0.002)  # loopback delivery

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def pair(udp_ports):
    robot_port, local_port = udp_ports
    robot = FakeRobot(robot_port, local_port)
    transport = SdkUdpTransport(UdpConfig(robot_ip="127.0.0.1", robot_port=robot_port, local_port=local_port,
                                          foot_force_scale=2.0))
    yield transport, robot
    transport.close()
    robot.close()


def test_a_valid_state_is_decoded(pair):
    transport, robot = pair
    robot.send(p.encode_low_state(low_state(tick=10)))
    s = transport.receive(now=5.0)
    assert s.stamp == 5.0 and s.tick == 10
    np.testing.assert_allclose(s.q[1:], spec.DEFAULT_JOINT_POS[1:], rtol=1e-6)
    assert s.q[0] == pytest.approx(0.3) and s.dq[0] == pytest.approx(0.5) and s.tau_est[0] == pytest.approx(1.5)
    np.testing.assert_allclose(s.foot_force, [20.0, 40.0, 0.0, 80.0])  # x foot_force_scale
    np.testing.assert_allclose(s.gyro, [0.1, 0.2, 0.3], rtol=1e-6)
    assert s.tilt() == pytest.approx(0.0)
    assert transport.receive(now=5.1) is None  # dropped: nothing new
    assert transport.counters["cycles_without_state"] == 1


def test_several_queued_states_yield_the_newest(pair):
    transport, robot = pair
    for tick in (1, 2, 3):
        robot.send(p.encode_low_state(low_state(tick)))
    assert transport.receive(0.0).tick == 3
    assert transport.receive(0.0) is None


def test_corrupted_truncated_and_oversized(pair):
    transport, robot = pair
    good = p.encode_low_state(low_state(tick=5))
    bad = bytearray(good)
    bad[300] ^= 0x10
    for packet in (bytes(bad), good[:700], good[:806], b"\xfe\xef\xff" + bytes(1000)):
        robot.send(packet)
        with pytest.raises(BadCrcError):
            transport.receive(0.0)
    # An oversized datagram whose first 807 bytes are a LowState: the SDK reads 807 bytes and accepts it.
    robot.send(good + bytes(64))
    assert transport.receive(0.0).tick == 5
    # Wrong head bytes: the SDK reports "nothing received".
    robot.send(b"\x00\x00" + good[2:])
    assert transport.receive(0.0) is None


def test_non_finite_values_reach_the_plausibility_gate(pair):
    transport, robot = pair
    gate = StateGate()
    fields = low_state(tick=1)
    fields.q[4] = np.nan
    robot.send(p.encode_low_state(fields))
    finding = transport.receive(0.0).implausible(gate)
    assert finding.cause == "non_finite" and finding.damp and "FL_thigh" in finding.message
    fields = low_state(tick=2)
    fields.quaternion = np.zeros(4)
    robot.send(p.encode_low_state(fields))
    assert transport.receive(0.0).implausible(gate).cause == "quaternion_norm"


def test_wrong_level_flag_and_motor_modes(pair):
    transport, robot = pair
    packet = bytearray(p.encode_low_state(low_state(tick=1)))
    packet[2] = 0x00  # not low-level
    packet[803:807] = p.packet_crc(bytes(packet)).to_bytes(4, "little")
    robot.send(bytes(packet))
    with pytest.raises(WrongLevelError) as err:
        transport.receive(0.0)
    assert err.value.damps
    fields = low_state(tick=2)
    fields.motor_mode[5] = 0x08  # FL_calf overheat
    robot.send(p.encode_low_state(fields))
    s = transport.receive(0.0)
    assert s.motor_error[5] == 0x08 and np.count_nonzero(s.motor_error) == 1
    finding = s.implausible(StateGate())
    assert finding.cause == "motor_error" and "FL_calf" in finding.message and finding.damp


def test_frozen_and_forged_ticks_are_refused_without_losing_the_live_stream(pair):
    transport, robot = pair
    robot.send(p.encode_low_state(low_state(tick=1000)))
    assert transport.receive(0.0).tick == 1000
    robot.send(p.encode_low_state(low_state(tick=1000)))  # the same packet again: frozen
    with pytest.raises(FrozenStateError):
        transport.receive(0.002)
    robot.send(p.encode_low_state(low_state(tick=(1000 + 0x7FFFFF00) & 0xFFFFFFFF)))  # one forged tick
    with pytest.raises(TickJumpError):
        transport.receive(0.004)
    for k in range(1, 60):  # the live stream goes on, nothing discarded
        robot.send(p.encode_low_state(low_state(tick=1000 + 2 * k)))
        assert transport.receive(0.004 + 0.002 * k).tick == 1000 + 2 * k


def test_delayed_states_are_stale_and_a_restarted_robot_is_followed(pair):
    transport, robot = pair
    robot.send(p.encode_low_state(low_state(tick=1000)))
    assert transport.receive(0.0).tick == 1000
    robot.send(p.encode_low_state(low_state(tick=990)))  # arrives after a newer one
    with pytest.raises(StaleStateError):
        transport.receive(0.0)
    robot.send(p.encode_low_state(low_state(tick=1002)))
    assert transport.receive(0.0).tick == 1002
    for k in range(TICK_RESYNC - 1):  # the robot restarted its counter
        robot.send(p.encode_low_state(low_state(tick=k)))
        with pytest.raises(StaleStateError):
            transport.receive(0.0)
    robot.send(p.encode_low_state(low_state(tick=TICK_RESYNC)))
    with pytest.raises(StateLossError) as err:  # re-synced, but the bridge damps (never re-syncs into driving)
        transport.receive(0.0)
    assert err.value.damps
    robot.send(p.encode_low_state(low_state(tick=TICK_RESYNC + 1)))
    assert transport.receive(0.0).tick == TICK_RESYNC + 1


def test_tick_wrap_around_is_not_stale(pair):
    transport, robot = pair
    robot.send(p.encode_low_state(low_state(tick=0xFFFFFFF0)))
    transport.receive(0.0)
    robot.send(p.encode_low_state(low_state(tick=4)))
    assert transport.receive(0.0).tick == 4


def test_command_on_the_wire(pair):
    transport, robot = pair
    q = spec.DEFAULT_JOINT_POS + 0.01
    targets = JointTargets(q, np.full(N, 0.25), np.full(N, 35.0), np.full(N, 0.5), np.linspace(-2.0, 2.0, N))
    transport.send(targets)
    wire, _ = robot.sock.recvfrom(2048)
    assert len(wire) == p.LOW_CMD_LENGTH
    cmd = p.decode_low_cmd(wire)
    assert np.all(cmd.mode[:N] == p.MODE_SERVO)
    np.testing.assert_allclose(cmd.q[:N], q, rtol=1e-6)
    np.testing.assert_allclose(cmd.kp[:N], 35.0)
    np.testing.assert_allclose(cmd.kd[:N], 0.5)
    np.testing.assert_allclose(cmd.tau[:N], targets.tau, atol=1 / 256)
    assert cmd.q[N] == pytest.approx(p.POS_STOP_F)  # unused slots keep InitCmdData's values


def test_port_in_use_and_bad_config(udp_ports):
    robot_port, local_port = udp_ports
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("", local_port))
    try:
        with pytest.raises(TransportOpenError, match=str(local_port)):
            SdkUdpTransport(UdpConfig(robot_ip="127.0.0.1", robot_port=robot_port, local_port=local_port))
    finally:
        blocker.close()
    with pytest.raises(ConfigError, match="robot_ip"):
        SdkUdpTransport(UdpConfig(robot_ip="robot.local"))
    assert UdpConfig(robot_port=0).problems()
