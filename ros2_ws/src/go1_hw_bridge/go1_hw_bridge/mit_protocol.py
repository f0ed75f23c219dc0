"""MIT-mode CAN motor protocol (Mini Cheetah / CubeMars AK "MIT mode"): frame packing. Pure functions.

Facts: mit_can_motor.md. Standard 11-bit ids; a command is 8 bytes to the motor's id,
`p 16 | v 12 | kp 12 | kd 12 | t 12` bits big-endian; the reply goes to the master id with the motor id in
data[0], then `p 16 | v 12 | t 12` (6 bytes). Newer CubeMars firmware appends temperature and an error code
(8 bytes), Ben Katz's STM32 firmware a bus voltage (7 bytes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from go1_hw_bridge.errors import BadLengthError, ConfigError

ENTER_MOTOR_MODE: bytes = bytes.fromhex("FFFFFFFFFFFFFFFC")
EXIT_MOTOR_MODE: bytes = bytes.fromhex("FFFFFFFFFFFFFFFD")
SET_ZERO: bytes = bytes.fromhex("FFFFFFFFFFFFFFFE")
SPECIAL_FRAMES: tuple[bytes, ...] = (ENTER_MOTOR_MODE, EXIT_MOTOR_MODE, SET_ZERO)
COMMAND_LENGTH: int = 8
REPLY_LENGTHS: tuple[int, ...] = (6, 7, 8)
VOLTAGE_MAX: float = 40.0  # V, full scale of the 7-byte reply's voltage byte (bgkatz VB_MAX)
# Error codes of the 8-byte reply (neurobionics TMotorCANControl).
MOTOR_ERRORS: dict[int, str] = {
    1: "over-temperature", 2: "over-current", 3: "over-voltage", 4: "under-voltage", 5: "encoder fault",
    6: "phase-current unbalance",
}


@dataclass(frozen=True)
class MitRanges:
    """Full-scale ranges the motor firmware encodes with; they differ per motor model and firmware."""

    p_min: float = -12.5
    p_max: float = 12.5
    v_min: float = -65.0
    v_max: float = 65.0
    kp_min: float = 0.0
    kp_max: float = 500.0
    kd_min: float = 0.0
    kd_max: float = 5.0
    t_min: float = -18.0
    t_max: float = 18.0

    def problems(self) -> list[str]:
        """Why these ranges are unusable; empty when valid."""
        out = []
        for name in ("p", "v", "kp", "kd", "t"):
            lo, hi = getattr(self, f"{name}_min"), getattr(self, f"{name}_max")
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                out.append(f"{name}_min < {name}_max required, got {lo} .. {hi}")
        return out


def float_to_uint(x: float, lo: float, hi: float, bits: int) -> int:
    """Firmware's float_to_uint, with the clamp the CubeMars sample adds (an out-of-range value must not wrap)."""
    x = min(max(x, lo), hi)
    return int((x - lo) * ((1 << bits) - 1) / (hi - lo))


def uint_to_float(u: int, lo: float, hi: float, bits: int) -> float:
    return u * (hi - lo) / ((1 << bits) - 1) + lo


@dataclass(frozen=True)
class MitCommand:
    """One motor command in the motor's own frame (output shaft)."""

    p: float
    v: float
    kp: float
    kd: float
    t: float


def pack_command(cmd: MitCommand, r: MitRanges) -> bytes:
    """8 data bytes of a command frame. Values outside the ranges are clamped to them."""
    p = float_to_uint(cmd.p, r.p_min, r.p_max, 16)
    v = float_to_uint(cmd.v, r.v_min, r.v_max, 12)
    kp = float_to_uint(cmd.kp, r.kp_min, r.kp_max, 12)
    kd = float_to_uint(cmd.kd, r.kd_min, r.kd_max, 12)
    t = float_to_uint(cmd.t, r.t_min, r.t_max, 12)
    return bytes((
        p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (kp >> 8), kp & 0xFF, kd >> 4, ((kd & 0xF) << 4) | (t >> 8),
        t & 0xFF,
    ))


def unpack_command(data: bytes, r: MitRanges) -> MitCommand:
    """Decode a command frame as the firmware does (special frames are compared before calling this).

    Raises:
        BadLengthError: not 8 bytes.
    """
    if len(data) != COMMAND_LENGTH:
        raise BadLengthError(f"MIT command must be {COMMAND_LENGTH} bytes, got {len(data)}")
    p = (data[0] << 8) | data[1]
    v = (data[2] << 4) | (data[3] >> 4)
    kp = ((data[3] & 0xF) << 8) | data[4]
    kd = (data[5] << 4) | (data[6] >> 4)
    t = ((data[6] & 0xF) << 8) | data[7]
    return MitCommand(
        uint_to_float(p, r.p_min, r.p_max, 16), uint_to_float(v, r.v_min, r.v_max, 12),
        uint_to_float(kp, r.kp_min, r.kp_max, 12), uint_to_float(kd, r.kd_min, r.kd_max, 12),
        uint_to_float(t, r.t_min, r.t_max, 12),
    )


@dataclass(frozen=True)
class MitReply:
    """A decoded reply; the optional fields are present only in the longer reply variants."""

    motor_id: int
    p: float
    v: float
    t: float
    temperature: float | None = None  # deg C (8-byte reply)
    error: int = 0  # error code (8-byte reply); 0 = none
    voltage: float | None = None  # V (7-byte reply)


def pack_reply(reply: MitReply, r: MitRanges, length: int = 6) -> bytes:
    """Reply data bytes as the firmware sends them; `length` picks the variant (6, 7 or 8)."""
    if length not in REPLY_LENGTHS:
        raise ConfigError(f"reply length must be one of {REPLY_LENGTHS}, got {length}")
    p = float_to_uint(reply.p, r.p_min, r.p_max, 16)
    v = float_to_uint(reply.v, r.v_min, r.v_max, 12)
    t = float_to_uint(reply.t, r.t_min, r.t_max, 12)
    data = bytes((reply.motor_id & 0xFF, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF))
    if length == 7:
        data += bytes((float_to_uint(reply.voltage or 0.0, 0.0, VOLTAGE_MAX, 8),))
    elif length == 8:
        temperature = int(min(max(reply.temperature or 0.0, 0.0), 255.0))
        data += bytes((temperature, reply.error & 0xFF))
    return data


def unpack_reply(data: bytes, r: MitRanges) -> MitReply:
    """Decode a reply's data bytes.

    Raises:
        BadLengthError: the length is none of the known variants (6, 7, 8).
    """
    if len(data) not in REPLY_LENGTHS:
        raise BadLengthError(f"MIT reply must be one of {REPLY_LENGTHS} bytes, got {len(data)}")
    p = (data[1] << 8) | data[2]
    v = (data[3] << 4) | (data[4] >> 4)
    t = ((data[4] & 0xF) << 8) | data[5]
    temperature, error, voltage = None, 0, None
    if len(data) == 7:
        voltage = uint_to_float(data[6], 0.0, VOLTAGE_MAX, 8)
    elif len(data) == 8:
        temperature, error = float(data[6]), data[7]
    return MitReply(
        data[0], uint_to_float(p, r.p_min, r.p_max, 16), uint_to_float(v, r.v_min, r.v_max, 12),
        uint_to_float(t, r.t_min, r.t_max, 12), temperature, error, voltage,
    )
