"""gamepad_node's decoding without a device: evdev InputEvents -> Joy in the joy package's SDL layout; recordings;
the clear message when no gamepad is there."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import yaml
from evdev import InputEvent
from evdev import ecodes as e
from hypothesis import given
from hypothesis import strategies as st

from impaired_loco_teleop.gamepad import (
    AxisRange,
    GamepadDecoder,
    is_gamepad,
    layout_for,
    read_recording,
    write_recording,
)
from impaired_loco_teleop.gamepad_node import GamepadConfig, find_gamepad
from impaired_loco_teleop.joy_teleop import JoyTeleop, load_mapping
from impaired_loco_ros.node_main import StartupError

PACKAGE = Path(__file__).resolve().parent.parent
# An Xbox pad under xpad: sticks -32768..32767, triggers 0..1023.
XPAD = {e.ABS_X: AxisRange(-32768, 32767), e.ABS_Y: AxisRange(-32768, 32767), e.ABS_RX: AxisRange(-32768, 32767),
        e.ABS_RY: AxisRange(-32768, 32767), e.ABS_Z: AxisRange(0, 1023), e.ABS_RZ: AxisRange(0, 1023)}


def frame(t: float, *changes: tuple[int, int, int]) -> list[InputEvent]:
    """Events stamped `t` and their SYN_REPORT."""
    sec, usec = int(t), int(round((t - int(t)) * 1e6))
    return [InputEvent(sec, usec, *c) for c in changes] + [InputEvent(sec, usec, e.EV_SYN, e.SYN_REPORT, 0)]


def test_sticks_triggers_and_buttons_in_the_sdl_layout():
    d = GamepadDecoder(XPAD, "xbox")
    assert not d.feed(InputEvent(0, 0, e.EV_ABS, e.ABS_Y, -32768))  # stick fully up, not yet reported
    assert d.joy()[0][1] == 0.0
    for ev in frame(0.0, (e.EV_ABS, e.ABS_X, -32768), (e.EV_ABS, e.ABS_Z, 1023), (e.EV_KEY, e.BTN_TL, 1),
                    (e.EV_KEY, e.BTN_X, 1), (e.EV_ABS, e.ABS_HAT0Y, -1)):
        d.feed(ev)
    axes, buttons = d.joy()
    assert axes[0] == pytest.approx(1.0) and axes[1] == pytest.approx(1.0), "+ = left / up"
    assert axes[4] == pytest.approx(-1.0) and axes[5] == 0.0, "LT pressed = -1, RT released = 0"
    assert buttons[9] == 1 and buttons[2] == 1 and buttons[11] == 1 and sum(buttons) == 3


def test_playstation_top_button_is_triangle():
    assert layout_for("Sony Interactive Entertainment DualSense Wireless Controller") == "playstation"
    assert layout_for("Microsoft X-Box One S pad") == "xbox"
    d = GamepadDecoder(XPAD, "playstation")
    for ev in frame(0.0, (e.EV_KEY, e.BTN_NORTH, 1)):
        d.feed(ev)
    assert d.joy()[1][3] == 1  # triangle


def test_dropped_events_release_everything():
    d = GamepadDecoder(XPAD)
    for ev in frame(0.0, (e.EV_KEY, e.BTN_TL, 1), (e.EV_ABS, e.ABS_Y, -32768)):
        d.feed(ev)
    d.feed(InputEvent(0, 1, e.EV_SYN, e.SYN_DROPPED, 0))
    d.feed(InputEvent(0, 2, e.EV_KEY, e.BTN_SOUTH, 1))  # part of the lost frame: ignored
    assert d.feed(InputEvent(0, 3, e.EV_SYN, e.SYN_REPORT, 0))
    axes, buttons = d.joy()
    assert sum(buttons) == 0 and axes[1] == 0.0


@given(st.lists(st.tuples(st.sampled_from([e.EV_KEY, e.EV_ABS, e.EV_SYN]), st.integers(0, 0x2ff),
                          st.integers(-(2**31), 2**31 - 1)), max_size=60))
def test_any_event_stream_decodes_to_bounded_joy(events):
    d = GamepadDecoder(XPAD)
    for etype, code, value in events:
        d.feed(InputEvent(0, 0, etype, code, value))
    d.feed(InputEvent(0, 0, e.EV_SYN, e.SYN_REPORT, 0))
    axes, buttons = d.joy()
    assert all(-1.0 <= a <= 1.0 for a in axes) and set(buttons) <= {0, 1}


def test_recording_round_trip_and_xbox_mapping_drives(tmp_path):
    events = frame(1.0, (e.EV_KEY, e.BTN_TL, 1), (e.EV_ABS, e.ABS_Y, -16384))
    path = tmp_path / "pad.jsonl"
    write_recording(path, "Xbox pad", "xbox", XPAD, events)
    header, ranges, back = read_recording(path)
    assert header["layout"] == "xbox" and ranges == XPAD
    assert [(x.sec, x.usec, x.type, x.code, x.value) for x in back] == [
        (x.sec, x.usec, x.type, x.code, x.value) for x in events]
    d = GamepadDecoder(ranges, "xbox")
    for ev in back:
        d.feed(ev)
    mapping = load_mapping("xbox")
    teleop = JoyTeleop(mapping, np.array([[-1.0, 1.5], [-0.3, 0.3], [-0.5, 0.5]]))
    out = teleop.update(*d.joy(), now=0.0)
    assert out.deadman and out.command[0] == pytest.approx(1.5 * (0.5 - mapping.dead_zone) / (1 - mapping.dead_zone),
                                                             abs=1e-3)


def test_bad_recording_names_the_line(tmp_path):
    path = tmp_path / "bad.jsonl"
    path.write_text('{"device": "x", "absinfo": {}}\n[1, 2, 3]\n')
    with pytest.raises(ValueError, match="line 2"):
        read_recording(path)


def test_no_gamepad_is_one_clear_message():
    if Path("/dev/input").is_dir():
        pytest.skip("this machine has input devices")
    with pytest.raises(StartupError, match="no gamepad found.*replay:=FILE"):
        find_gamepad("")


def test_is_gamepad_wants_buttons_and_sticks():
    assert is_gamepad({e.EV_KEY: [e.BTN_SOUTH], e.EV_ABS: [(e.ABS_X, None)]})
    assert not is_gamepad({e.EV_KEY: [e.KEY_A], e.EV_ABS: []})


def test_yaml_defaults():
    data = yaml.safe_load((PACKAGE / "config" / "gamepad_node.yaml").read_text())
    assert data["gamepad_node"]["ros__parameters"] == asdict(GamepadConfig())
