"""joy_teleop's logic without ROS: deadman, scaling to the bundle's ranges, chords, timeouts, the three mappings."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from impaired_loco_teleop.joy_teleop import (
    ACTIONS,
    JoyMapping,
    JoyTeleop,
    JoyTeleopConfig,
    MappingError,
    bundle_command_ranges,
    dead_zone,
    load_mapping,
)

PACKAGE = Path(__file__).resolve().parent.parent
RANGES = np.array([[-1.0, 1.5], [-0.3, 0.3], [-0.5, 0.5]])
CONTROLLERS = ("go1_remote", "xbox", "playstation")


def joy(mapping: JoyMapping, pressed=(), vx=0.0, vy=0.0, yaw=0.0, n_axes=8, n_buttons=21):
    """A Joy message (axes, buttons) for `mapping` with these named buttons/triggers pressed and stick values."""
    axes, buttons = [0.0] * n_axes, [0] * n_buttons
    for name, trigger in mapping.triggers.items():
        axes[trigger.axis] = trigger.pressed if name in pressed else trigger.rest
    for name in pressed:
        if name in mapping.buttons:
            buttons[mapping.buttons[name]] = 1
    for value, key in ((vx, "vx"), (vy, "vy"), (yaw, "yaw")):
        axes[mapping.axes[key].axis] = value * mapping.axes[key].sign
    return axes, buttons


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_every_shipped_mapping_loads_and_binds_every_action(controller):
    mapping = load_mapping(controller)
    # The Go1 remote's e-stop release is the hardware bridge's own chord, read from LowState, not a service call.
    expected = set(ACTIONS) - ({"estop_reset"} if controller == "go1_remote" else set())
    assert mapping.controller == controller and set(mapping.chords) == expected


@given(st.floats(-1, 1), st.floats(0, 0.5))
def test_dead_zone_is_continuous_and_keeps_full_range(value, zone):
    out = dead_zone(value, zone)
    assert abs(out) <= 1.0 and (out == 0.0) == (abs(value) <= zone)
    assert dead_zone(1.0, zone) == 1.0 and dead_zone(-1.0, zone) == -1.0
    assert abs(out) <= abs(value) + 1e-12 or abs(value) > zone


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_deadman_gates_the_stick(controller):
    mapping = load_mapping(controller)
    teleop = JoyTeleop(mapping, RANGES)
    out = teleop.update(*joy(mapping, vx=1.0, yaw=-1.0), now=0.0)
    assert not out.deadman and np.all(out.command == 0.0)
    out = teleop.update(*joy(mapping, pressed=mapping.deadman[:1], vx=1.0, vy=-1.0, yaw=-1.0), now=0.1)
    np.testing.assert_allclose(out.command, [1.5, -0.3, -0.5])  # full stick = the range's ends
    out = teleop.update(*joy(mapping, pressed=mapping.deadman[:1], vx=-1.0), now=0.2)
    np.testing.assert_allclose(out.command, [-1.0, 0.0, 0.0])
    out = teleop.update(*joy(mapping, vx=1.0), now=0.3)  # released
    assert np.all(out.command == 0.0) and np.all(teleop.command(0.3) == 0.0)


def test_silence_zeroes_the_command():
    mapping = load_mapping("xbox")
    teleop = JoyTeleop(mapping, RANGES, joy_timeout=0.5)
    teleop.update(*joy(mapping, pressed=("LB",), vx=0.5), now=10.0)
    assert teleop.command(10.4)[0] > 0.0
    assert np.all(teleop.command(10.6) == 0.0)


def test_chords_fire_once_on_the_rising_edge():
    mapping = load_mapping("go1_remote")
    teleop = JoyTeleop(mapping, RANGES, chord_frames=3)

    def actions(*pressed, now):
        return teleop.update(*joy(mapping, pressed=pressed), now=now).actions

    assert actions("B", now=0.0) == []  # B alone: nothing
    assert actions("B", "L2", now=0.1) == ["damp"]  # damp at once
    assert actions("B", "L2", now=0.2) == []  # held: no repeat
    assert actions("L2", now=0.3) == []
    # Other chords: alone, for chord_frames messages in a row, then once.
    assert [actions("L2", "A", now=0.4 + 0.02 * k) for k in range(5)] == [[], [], ["stand"], [], []]
    assert actions("L2", now=0.6) == []
    assert [actions("L2", "start", "L1", now=0.7 + 0.02 * k) for k in range(5)] == [[]] * 5  # not alone
    assert [actions("L2", "start", now=0.9 + 0.02 * k) for k in range(3)] == [[], [], ["walk"]]
    # Damp is never delayed by what else is held.
    assert actions("L2", "B", "L1", now=1.0) == ["damp"]


def test_analog_trigger_counts_past_halfway():
    mapping = load_mapping("xbox")
    teleop = JoyTeleop(mapping, RANGES)
    axes, buttons = joy(mapping, pressed=("B",))
    axes[mapping.triggers["LT"].axis] = -0.4
    assert teleop.update(axes, buttons, now=0.0).actions == []
    axes[mapping.triggers["LT"].axis] = -0.6
    assert teleop.update(axes, buttons, now=0.1).actions == ["damp"]


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=8),
       st.lists(st.integers(0, 1), min_size=0, max_size=21))
def test_any_joy_message_gives_a_command_within_the_ranges(axes, buttons):
    for controller in CONTROLLERS:
        out = JoyTeleop(load_mapping(controller), RANGES).update(axes, buttons, now=0.0)
        assert np.all(np.isfinite(out.command))
        assert np.all(out.command >= RANGES[:, 0]) and np.all(out.command <= RANGES[:, 1])


def test_bad_mappings_are_clear_errors(tmp_path):
    base = yaml.safe_load((PACKAGE / "config" / "joy" / "xbox.yaml").read_text())
    with pytest.raises(MappingError, match="known: go1_remote, playstation, xbox"):
        load_mapping("nintendo")
    broken = dict(base, chords={**base["chords"], "stand": ["A"]})
    with pytest.raises(MappingError, match="at least two buttons"):
        JoyMapping.from_dict(broken)
    broken = dict(base, deadman=["Z"])
    with pytest.raises(MappingError, match="unknown buttons"):
        JoyMapping.from_dict(broken)
    broken = dict(base, chords={k: v for k, v in base["chords"].items() if k != "damp"})
    with pytest.raises(MappingError, match="damp chord is required"):
        JoyMapping.from_dict(broken)


def test_bundle_ranges_and_yaml_defaults():
    np.testing.assert_allclose(bundle_command_ranges("go1_fault_aware"), RANGES)
    with pytest.raises(MappingError, match="no policy bundle"):
        bundle_command_ranges("/nonexistent/bundle")
    data = yaml.safe_load((PACKAGE / "config" / "joy_teleop.yaml").read_text())
    assert data["joy_teleop"]["ros__parameters"] == asdict(JoyTeleopConfig())


@given(st.sampled_from(CONTROLLERS), st.lists(st.floats(-1, 1), min_size=8, max_size=8),
       st.lists(st.integers(0, 1), min_size=21, max_size=21))
def test_without_the_deadman_the_command_is_zero(controller, axes, buttons):
    mapping = load_mapping(controller)
    teleop = JoyTeleop(mapping, RANGES)
    for name in mapping.deadman:
        if name in mapping.buttons:
            buttons[mapping.buttons[name]] = 0
        else:
            axes[mapping.triggers[name].axis] = mapping.triggers[name].rest
    out = teleop.update(axes, buttons, now=0.0)
    assert not out.deadman and np.all(out.command == 0.0) and np.all(teleop.command(0.0) == 0.0)
