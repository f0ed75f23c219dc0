"""MIT-mode CAN frames: hand-packed bit fields, round trips, reply variants, bad lengths."""

from __future__ import annotations

import pytest

from go1_hw_bridge.errors import BadLengthError
from go1_hw_bridge.mit_protocol import (
    MitCommand,
    MitRanges,
    MitReply,
    float_to_uint,
    pack_command,
    pack_reply,
    unpack_command,
    unpack_reply,
)

R = MitRanges()  # p +-12.5, v +-65, kp 0..500, kd 0..5, t +-18


def test_zero_command_packs_as_computed_by_hand():
    # p: 12.5 * 65535 / 25 = 32767.5 -> 32767 = 0x7FFF; v: 65 * 4095 / 130 = 2047.5 -> 0x7FF;
    # kp = kd = 0; t: 18 * 4095 / 36 -> 0x7FF.  p16 v12 kp12 kd12 t12 big-endian:
    assert pack_command(MitCommand(0.0, 0.0, 0.0, 0.0, 0.0), R).hex() == "7fff7ff0000007ff"


def test_full_scale_and_clamping():
    top = pack_command(MitCommand(12.5, 65.0, 500.0, 5.0, 18.0), R)
    assert top == bytes.fromhex("ffffffffffffffff")
    assert pack_command(MitCommand(99.0, 999.0, 9e9, 9.0, 99.0), R) == top  # clamped, not wrapped
    assert pack_command(MitCommand(-99.0, -999.0, -1.0, -1.0, -99.0), R) == bytes(8)
    assert float_to_uint(1e9, -1.0, 1.0, 12) == 4095


def test_command_round_trip_within_resolution():
    cmd = MitCommand(1.234, -7.5, 60.0, 3.0, -4.2)
    back = unpack_command(pack_command(cmd, R), R)
    assert back.p == pytest.approx(cmd.p, abs=25 / 65535)
    assert back.v == pytest.approx(cmd.v, abs=130 / 4095)
    assert back.kp == pytest.approx(cmd.kp, abs=500 / 4095)
    assert back.kd == pytest.approx(cmd.kd, abs=5 / 4095)
    assert back.t == pytest.approx(cmd.t, abs=36 / 4095)
    with pytest.raises(BadLengthError):
        unpack_command(bytes(7), R)


@pytest.mark.parametrize("length", [6, 7, 8])
def test_reply_variants_round_trip(length):
    reply = MitReply(5, -0.75, 12.0, 3.3, temperature=44.0, error=0, voltage=24.0)
    data = pack_reply(reply, R, length)
    assert len(data) == length and data[0] == 5
    back = unpack_reply(data, R)
    assert back.motor_id == 5
    assert back.p == pytest.approx(-0.75, abs=25 / 65535)
    assert back.v == pytest.approx(12.0, abs=130 / 4095)
    assert back.t == pytest.approx(3.3, abs=36 / 4095)
    assert (back.temperature == 44.0) == (length == 8)
    assert (back.voltage is not None) == (length == 7)


def test_reply_error_code_and_bad_lengths():
    data = pack_reply(MitReply(2, 0.0, 0.0, 0.0, temperature=90.0, error=1), R, 8)
    assert unpack_reply(data, R).error == 1
    for n in (0, 3, 5, 9):
        with pytest.raises(BadLengthError):
            unpack_reply(bytes(n), R)


def test_ranges_validation():
    assert R.problems() == []
    assert MitRanges(p_min=1.0, p_max=1.0).problems()
