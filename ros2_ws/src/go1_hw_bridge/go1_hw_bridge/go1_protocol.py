"""Go1 low-level UDP wire format (legged SDK v3.8): LowCmd (614 bytes) and LowState (807 bytes), CRC. Pure functions.

The bridge's `udp` transport lets the official SDK binding pack and unpack; this codec is the other side of the
wire (the robot emulator) and what the tests craft good and bad packets with. The layout is the SDK's
"refined" wire format (facts: go1_lowlevel_udp.md 1.3), not `sizeof(LowCmd)`: per motor 27 bytes on the way
out (tau, Kp, Kd as int16 fixed point) and 32 bytes on the way back (ddq, tauEst as int16).
"""

from __future__ import annotations

import binascii
from dataclasses import dataclass, field

import numpy as np

from go1_hw_bridge.errors import BadCrcError, BadHeaderError, BadLengthError

LOW_CMD_LENGTH: int = 614
LOW_STATE_LENGTH: int = 807
HEAD: bytes = b"\xfe\xef"
LEVEL_LOW: int = 0xFF
NUM_MOTORS: int = 20  # motor slots on the wire; the Go1 uses 0..11
MODE_SERVO: int = 0x0A
MODE_DAMPING: int = 0x00
POS_STOP_F: float = 2.146e9  # comm.h: "no position target"
VEL_STOP_F: float = 16000.0  # comm.h: "no velocity target"
TAU_SCALE: float = 256.0  # wire tau and tauEst: Q8.8 N m
KP_SCALE: float = 32.0
KD_SCALE: float = 16.0

_HEADER = [
    ("head", "u1", (2,)), ("levelFlag", "u1"), ("frameReserve", "u1"),
    ("SN", "<u4", (2,)), ("version", "<u4", (2,)), ("bandWidth", "<u2"),
]
MOTOR_CMD_DTYPE = np.dtype([
    ("mode", "u1"), ("q", "<f4"), ("dq", "<f4"), ("tau", "<i2"), ("Kp", "<i2"), ("Kd", "<i2"),
    ("reserve", "<u4", (3,)),
])
LOW_CMD_DTYPE = np.dtype(_HEADER + [
    ("motorCmd", MOTOR_CMD_DTYPE, (NUM_MOTORS,)), ("bms_off", "u1"), ("bms_reserve", "u1", (3,)),
    ("wirelessRemote", "u1", (40,)), ("reserve", "<u4"), ("crc", "<u4"),
])
MOTOR_STATE_DTYPE = np.dtype([
    ("mode", "u1"), ("q", "<f4"), ("dq", "<f4"), ("ddq", "<i2"), ("tauEst", "<i2"),
    ("q_raw", "<f4"), ("dq_raw", "<f4"), ("ddq_raw", "<i2"), ("temperature", "i1"), ("reserve", "<u4", (2,)),
])
IMU_DTYPE = np.dtype([
    ("quaternion", "<f4", (4,)), ("gyroscope", "<f4", (3,)), ("accelerometer", "<f4", (3,)),
    ("rpy", "<f4", (3,)), ("temperature", "i1"),
])
BMS_STATE_DTYPE = np.dtype([
    ("version_h", "u1"), ("version_l", "u1"), ("bms_status", "u1"), ("SOC", "u1"), ("current", "<i4"),
    ("cycle", "<u2"), ("BQ_NTC", "i1", (2,)), ("MCU_NTC", "i1", (2,)), ("cell_vol", "u1", (10,)),
])
LOW_STATE_DTYPE = np.dtype(_HEADER + [
    ("imu", IMU_DTYPE), ("motorState", MOTOR_STATE_DTYPE, (NUM_MOTORS,)), ("bms", BMS_STATE_DTYPE),
    ("footForce", "<i2", (4,)), ("footForceEst", "<i2", (4,)), ("tick", "<u4"),
    ("wirelessRemote", "u1", (40,)), ("reserve", "<u4"), ("crc", "<u4"),
])

# CRC-32/MPEG-2 (the SDK's word-wise STM32 CRC) computed with zlib's reflected CRC-32: reflecting every input
# byte and the result turns one into the other (same polynomial, init 0xFFFFFFFF, no final xor). Bit-by-bit in
# Python it would cost ~2 ms per packet; this is a few microseconds.
_BIT_REVERSED = bytes(int(f"{b:08b}"[::-1], 2) for b in range(256))


def _reverse32(x: int) -> int:
    return int(f"{x:032b}"[::-1], 2)


def crc32_words(data: bytes) -> int:
    """The SDK's `crc32(uint32_t* p, n)`: MSB-first CRC-32 over little-endian 32-bit words, init ~0, no xorout."""
    if len(data) % 4:
        raise ValueError(f"CRC input must be whole 32-bit words, got {len(data)} bytes")
    big_endian = np.frombuffer(data, dtype="<u4").astype(">u4").tobytes()
    register = binascii.crc32(big_endian.translate(_BIT_REVERSED)) ^ 0xFFFFFFFF
    return _reverse32(register)


def packet_crc(packet: bytes) -> int:
    """CRC the SDK stores at `len - 4`: over the first `(len >> 2) - 1` words."""
    return crc32_words(bytes(packet[: 4 * ((len(packet) >> 2) - 1)]))


def _to_fixed(value: np.ndarray, scale: float) -> np.ndarray:
    # The SDK truncates toward zero; on overflow x86 wraps and arm64 saturates. Saturating is the safe choice
    # for a robot-side encoder; the safety layer keeps commands far inside the range anyway.
    scaled = np.trunc(np.asarray(value, dtype=np.float64) * scale)
    return np.clip(scaled, -32768, 32767).astype(np.int16)


def _check_frame(packet: bytes, length: int) -> np.void:
    if len(packet) != length:
        raise BadLengthError(f"expected {length} bytes, got {len(packet)}")
    if packet[:2] != HEAD or packet[2] != LEVEL_LOW:
        raise BadHeaderError(f"head/level {packet[:3].hex()} is not {HEAD.hex()}{LEVEL_LOW:02x}")
    record = np.frombuffer(packet, dtype=LOW_CMD_DTYPE if length == LOW_CMD_LENGTH else LOW_STATE_DTYPE)[0]
    expected = packet_crc(packet)
    if int(record["crc"]) != expected:
        raise BadCrcError(f"crc {int(record['crc']):#010x}, computed {expected:#010x}")
    return record


def _header(length: int) -> np.ndarray:
    rec = np.zeros(1, dtype=LOW_CMD_DTYPE if length == LOW_CMD_LENGTH else LOW_STATE_DTYPE)
    rec["head"] = np.frombuffer(HEAD, dtype="u1")
    rec["levelFlag"] = LEVEL_LOW
    return rec


def _seal(rec: np.ndarray) -> bytes:
    buf = bytearray(rec.tobytes())
    buf[-4:] = packet_crc(bytes(buf)).to_bytes(4, "little")
    return bytes(buf)


@dataclass
class MotorCommands:
    """The per-motor part of a LowCmd, arrays of NUM_MOTORS. Defaults are what `InitCmdData` writes."""

    mode: np.ndarray = field(default_factory=lambda: np.full(NUM_MOTORS, MODE_SERVO, dtype=np.uint8))
    q: np.ndarray = field(default_factory=lambda: np.full(NUM_MOTORS, POS_STOP_F))
    dq: np.ndarray = field(default_factory=lambda: np.full(NUM_MOTORS, VEL_STOP_F))
    tau: np.ndarray = field(default_factory=lambda: np.zeros(NUM_MOTORS))
    kp: np.ndarray = field(default_factory=lambda: np.zeros(NUM_MOTORS))
    kd: np.ndarray = field(default_factory=lambda: np.zeros(NUM_MOTORS))


def encode_low_cmd(cmd: MotorCommands) -> bytes:
    """A 614-byte LowCmd, as `UDP::SetSend(LowCmd&)` builds it (plain CRC)."""
    rec = _header(LOW_CMD_LENGTH)
    m = rec["motorCmd"][0]
    m["mode"], m["q"], m["dq"] = cmd.mode, cmd.q, cmd.dq
    m["tau"], m["Kp"], m["Kd"] = _to_fixed(cmd.tau, TAU_SCALE), _to_fixed(cmd.kp, KP_SCALE), _to_fixed(cmd.kd, KD_SCALE)
    return _seal(rec)


def decode_low_cmd(packet: bytes) -> MotorCommands:
    """Decode a LowCmd as the motor board would.

    Raises:
        BadLengthError, BadHeaderError, BadCrcError: the packet is not a valid LowCmd.
    """
    m = _check_frame(packet, LOW_CMD_LENGTH)["motorCmd"]
    return MotorCommands(
        mode=m["mode"].copy(), q=m["q"].astype(np.float64), dq=m["dq"].astype(np.float64),
        tau=m["tau"] / TAU_SCALE, kp=m["Kp"] / KP_SCALE, kd=m["Kd"] / KD_SCALE,
    )


@dataclass
class LowStateFields:
    """What a LowState carries that the bridge reads; arrays per motor have NUM_MOTORS entries."""

    motor_mode: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau_est: np.ndarray
    temperature: np.ndarray
    quaternion: np.ndarray  # (4,) w, x, y, z
    gyroscope: np.ndarray  # (3,) rad/s
    accelerometer: np.ndarray  # (3,) m/s^2
    rpy: np.ndarray  # (3,) rad
    foot_force: np.ndarray  # (4,) raw sensor units, leg order
    foot_force_est: np.ndarray  # (4,)
    tick: int
    imu_temperature: int = 0
    wireless_remote: bytes = bytes(40)  # the handheld remote (go1_hw_bridge.remote)


def encode_low_state(s: LowStateFields) -> bytes:
    """An 807-byte LowState as the robot sends it (plain CRC; the SDK checks it in `Recv()`)."""
    rec = _header(LOW_STATE_LENGTH)
    imu = rec["imu"]
    imu["quaternion"], imu["gyroscope"], imu["accelerometer"] = s.quaternion, s.gyroscope, s.accelerometer
    imu["rpy"], imu["temperature"] = s.rpy, s.imu_temperature
    m = rec["motorState"][0]
    m["mode"], m["q"], m["dq"], m["q_raw"], m["dq_raw"] = s.motor_mode, s.q, s.dq, s.q, s.dq
    m["ddq"] = m["ddq_raw"] = np.clip(np.trunc(s.ddq), -32768, 32767).astype(np.int16)
    m["tauEst"] = _to_fixed(s.tau_est, TAU_SCALE)
    m["temperature"] = s.temperature
    rec["footForce"] = np.clip(np.rint(s.foot_force), -32768, 32767).astype(np.int16)
    rec["footForceEst"] = np.clip(np.rint(s.foot_force_est), -32768, 32767).astype(np.int16)
    rec["tick"] = s.tick & 0xFFFFFFFF
    rec["wirelessRemote"] = np.frombuffer(s.wireless_remote, dtype="u1")
    return _seal(rec)


def decode_low_state(packet: bytes) -> LowStateFields:
    """Decode a LowState as `UDP::Recv()` + `GetRecv(LowState&)` do.

    Raises:
        BadLengthError, BadHeaderError, BadCrcError: the packet is not a valid LowState.
    """
    rec = _check_frame(packet, LOW_STATE_LENGTH)
    m, imu = rec["motorState"], rec["imu"]
    return LowStateFields(
        motor_mode=m["mode"].copy(), q=m["q"].astype(np.float64), dq=m["dq"].astype(np.float64),
        ddq=m["ddq"].astype(np.float64), tau_est=m["tauEst"] / TAU_SCALE, temperature=m["temperature"].copy(),
        quaternion=imu["quaternion"].astype(np.float64), gyroscope=imu["gyroscope"].astype(np.float64),
        accelerometer=imu["accelerometer"].astype(np.float64), rpy=imu["rpy"].astype(np.float64),
        foot_force=rec["footForce"].astype(np.float64), foot_force_est=rec["footForceEst"].astype(np.float64),
        tick=int(rec["tick"]), imu_temperature=int(imu["temperature"]),
        wireless_remote=rec["wirelessRemote"].tobytes(),
    )
