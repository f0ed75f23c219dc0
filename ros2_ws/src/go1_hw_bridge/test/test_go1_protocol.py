"""Go1 low-level wire codec: layout, CRC against a bit-by-bit oracle, and the official SDK as the peer."""

from __future__ import annotations

import socket
import struct

import numpy as np
import pytest

from go1_hw_bridge import go1_protocol as p
from go1_hw_bridge.errors import BadCrcError, BadHeaderError, BadLengthError

sdk = pytest.importorskip("unitree_legged_sdk.robot_interface")


def crc_mpeg2_bytes(data: bytes) -> int:
    """CRC-32/MPEG-2 over bytes, bit by bit (poly 0x04C11DB7, init ~0, MSB first, no xorout)."""
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte << 24
        for _ in range(8):
            crc = ((crc << 1) ^ 0x04C11DB7) if crc & 0x80000000 else (crc << 1)
            crc &= 0xFFFFFFFF
    return crc


def crc_sdk_words(data: bytes) -> int:
    """The SDK's crc32(uint32_t*, n) exactly as the facts write it: each LE word, bits 31..0."""
    crc = 0xFFFFFFFF
    for (word,) in struct.iter_unpack("<I", data):
        for bit in range(31, -1, -1):
            msb = crc >> 31
            crc = (crc << 1) & 0xFFFFFFFF
            if msb ^ ((word >> bit) & 1):
                crc ^= 0x04C11DB7
    return crc


def test_wire_layout_matches_the_sdk_binary():
    assert p.LOW_CMD_DTYPE.itemsize == p.LOW_CMD_LENGTH == 614
    assert p.LOW_STATE_DTYPE.itemsize == p.LOW_STATE_LENGTH == 807
    assert p.MOTOR_CMD_DTYPE.itemsize == 27 and p.MOTOR_STATE_DTYPE.itemsize == 32
    cmd, state = p.LOW_CMD_DTYPE.fields, p.LOW_STATE_DTYPE.fields
    assert (cmd["motorCmd"][1], cmd["bms_off"][1], cmd["wirelessRemote"][1], cmd["crc"][1]) == (22, 562, 566, 610)
    assert (state["imu"][1], state["motorState"][1], state["bms"][1]) == (22, 75, 715)
    assert (state["footForce"][1], state["footForceEst"][1], state["tick"][1], state["crc"][1]) == (739, 747, 755, 803)


def test_crc_oracles_agree_with_the_published_vectors():
    assert crc_mpeg2_bytes(b"123456789") == 0x0376E6E7
    assert crc_sdk_words(b"\0\0\0\0") == 0xC704DD7B
    assert p.crc32_words(b"\0\0\0\0") == 0xC704DD7B


def test_fast_crc_equals_the_bitwise_sdk_algorithm():
    rng = np.random.default_rng(0)
    for n_words in (1, 2, 7, 152, 200):
        data = rng.integers(0, 256, 4 * n_words, dtype=np.uint8).tobytes()
        assert p.crc32_words(data) == crc_sdk_words(data)
        # and the SDK's word CRC is MPEG-2 over each word's bytes in big-endian order
        swapped = np.frombuffer(data, "<u4").astype(">u4").tobytes()
        assert p.crc32_words(data) == crc_mpeg2_bytes(swapped)
    with pytest.raises(ValueError):
        p.crc32_words(b"abc")


def test_init_cmd_packet_is_the_documented_one():
    packet = p.encode_low_cmd(p.MotorCommands())
    assert len(packet) == 614
    assert int.from_bytes(packet[610:614], "little") == 0x347FF0E2
    assert packet[:40].hex() == "feefff00" + "00" * 18 + "0ab9d2ff4e00007a46" + "00" * 9


@pytest.fixture
def sdk_pair(udp_ports):
    """The SDK client and a raw socket standing in for the robot."""
    robot_port, local_port = udp_ports
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", robot_port))
    robot.settimeout(1.0)
    udp = sdk.UDP(p.LEVEL_LOW, local_port, "127.0.0.1", robot_port)
    yield udp, robot, ("127.0.0.1", local_port)
    robot.close()


def test_our_low_cmd_bytes_equal_the_sdk_bytes(sdk_pair):
    udp, robot, _ = sdk_pair
    rng = np.random.default_rng(1)
    cmd = sdk.LowCmd()
    udp.InitCmdData(cmd)
    ours = p.MotorCommands()
    for i in range(12):
        m = cmd.motorCmd[i]
        m.q, m.dq = float(rng.uniform(-3, 3)), float(rng.uniform(-20, 20))
        m.tau, m.Kp, m.Kd = float(rng.uniform(-30, 30)), float(rng.uniform(0, 300)), float(rng.uniform(0, 10))
        ours.q[i], ours.dq[i], ours.tau[i], ours.kp[i], ours.kd[i] = m.q, m.dq, m.tau, m.Kp, m.Kd
    udp.SetSend(cmd)
    udp.Send()
    wire, _ = robot.recvfrom(2048)
    assert wire == p.encode_low_cmd(ours)
    decoded = p.decode_low_cmd(wire)
    np.testing.assert_allclose(decoded.tau[:12], ours.tau[:12], atol=1 / 256)
    np.testing.assert_allclose(decoded.kp[:12], ours.kp[:12], atol=1 / 32)
    np.testing.assert_allclose(decoded.kd[:12], ours.kd[:12], atol=1 / 16)
    np.testing.assert_array_equal(decoded.mode, np.full(20, p.MODE_SERVO))


def _state_fields(rng: np.random.Generator, tick: int = 7) -> p.LowStateFields:
    quat = rng.normal(size=4)
    return p.LowStateFields(
        motor_mode=np.full(20, p.MODE_SERVO, dtype=np.uint8), q=rng.uniform(-2, 2, 20), dq=rng.uniform(-9, 9, 20),
        ddq=rng.uniform(-100, 100, 20), tau_est=rng.uniform(-30, 30, 20), temperature=np.full(20, 41, dtype=np.int8),
        quaternion=quat / np.linalg.norm(quat), gyroscope=rng.normal(size=3), accelerometer=rng.normal(size=3),
        rpy=rng.normal(size=3), foot_force=rng.uniform(0, 200, 4), foot_force_est=rng.uniform(0, 200, 4), tick=tick,
    )


def test_sdk_decodes_our_low_state(sdk_pair):
    udp, robot, peer = sdk_pair
    fields = _state_fields(np.random.default_rng(2), tick=123456)
    robot.sendto(p.encode_low_state(fields), peer)
    state = sdk.LowState()
    for _ in range(100):  # the datagram is in flight for microseconds
        if udp.Recv() == 0:
            break
    udp.GetRecv(state)
    got_q = np.array([m.q for m in state.motorState[:12]])
    np.testing.assert_allclose(got_q, fields.q[:12], rtol=1e-6)
    np.testing.assert_allclose([m.tauEst for m in state.motorState[:12]], fields.tau_est[:12], atol=1 / 256)
    assert [m.temperature for m in state.motorState[:3]] == [41, 41, 41]
    np.testing.assert_allclose(state.imu.quaternion, fields.quaternion, rtol=1e-6)
    np.testing.assert_array_equal(state.footForce, np.rint(fields.foot_force))
    assert state.tick == 123456
    assert p.decode_low_state(p.encode_low_state(fields)).tick == 123456


def test_decoders_reject_bad_packets_with_typed_errors():
    good = p.encode_low_cmd(p.MotorCommands())
    with pytest.raises(BadLengthError):
        p.decode_low_cmd(good[:-1])
    with pytest.raises(BadLengthError):
        p.decode_low_cmd(good + b"\0")
    with pytest.raises(BadHeaderError):
        p.decode_low_cmd(b"\0" + good[1:])
    with pytest.raises(BadHeaderError):
        p.decode_low_cmd(good[:2] + b"\xee" + good[3:])
    corrupted = bytearray(good)
    corrupted[100] ^= 0x01
    with pytest.raises(BadCrcError):
        p.decode_low_cmd(bytes(corrupted))
    state = p.encode_low_state(_state_fields(np.random.default_rng(3)))
    corrupted = bytearray(state)
    corrupted[500] ^= 0x80
    with pytest.raises(BadCrcError):
        p.decode_low_state(bytes(corrupted))


def test_fixed_point_saturates_instead_of_wrapping():
    cmd = p.MotorCommands()
    cmd.tau[0], cmd.kp[0], cmd.kd[0] = 1000.0, 5000.0, -1e6
    decoded = p.decode_low_cmd(p.encode_low_cmd(cmd))
    assert decoded.tau[0] == pytest.approx(32767 / 256)
    assert decoded.kp[0] == pytest.approx(32767 / 32)
    assert decoded.kd[0] == pytest.approx(-32768 / 16)
