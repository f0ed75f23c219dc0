"""Transport udp (the official SDK binding) against a raw socket playing the robot: good, dropped, delayed,
corrupted, truncated, oversized and NaN-carrying LowStates, and what goes out on the wire."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from impaired_loco import robot_spec as spec

from go1_hw_bridge import go1_protocol as p
from go1_hw_bridge.errors import BadCrcError, ConfigError, InvalidStateError, StaleStateError, TransportOpenError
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


def test_non_finite_values_are_rejected(pair):
    transport, robot = pair
    fields = low_state(tick=1)
    fields.q[4] = np.nan
    robot.send(p.encode_low_state(fields))
    with pytest.raises(InvalidStateError):
        transport.receive(0.0)
    fields = low_state(tick=2)
    fields.quaternion = np.zeros(4)
    robot.send(p.encode_low_state(fields))
    with pytest.raises(InvalidStateError, match="quaternion"):
        transport.receive(0.0)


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
    assert transport.receive(0.0).tick == TICK_RESYNC
    assert transport.counters["tick_resyncs"] == 1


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
