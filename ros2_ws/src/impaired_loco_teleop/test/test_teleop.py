"""Unit tests of the keyboard teleop logic (teleop.py), without ROS or a terminal."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import yaml

from impaired_loco_teleop.teleop import TeleopConfig, TeleopState

PACKAGE = Path(__file__).resolve().parent.parent


def press(state: TeleopState, keys: str) -> np.ndarray:
    for key in keys:
        state.press(key)
    return state.command


def test_yaml_defaults_equal_the_declared_defaults():
    data = yaml.safe_load((PACKAGE / "config" / "teleop_keyboard.yaml").read_text())
    assert data["teleop_keyboard"]["ros__parameters"] == dataclasses.asdict(TeleopConfig())


def test_keys_step_each_component_and_space_stops():
    state = TeleopState(TeleopConfig())
    np.testing.assert_allclose(press(state, "www"), [0.3, 0.0, 0.0])
    np.testing.assert_allclose(press(state, "aq"), [0.3, 0.1, 0.1])
    np.testing.assert_allclose(press(state, "sdde"), [0.2, -0.1, 0.0])
    np.testing.assert_array_equal(press(state, " "), [0.0, 0.0, 0.0])


def test_repeated_presses_land_on_zero_exactly_and_stop_at_the_limits():
    state = TeleopState(TeleopConfig())
    assert press(state, "w" * 7 + "s" * 7)[0] == 0.0
    assert press(state, "w" * 40)[0] == 1.5
    assert press(state, "e" * 40)[2] == -1.0


def test_upper_case_works_and_other_keys_do_nothing():
    state = TeleopState(TeleopConfig())
    np.testing.assert_allclose(press(state, "W?\x1b9"), [0.1, 0.0, 0.0])


def test_quit_keys_zero_the_command():
    for key in ("x", "\x03"):
        state = TeleopState(TeleopConfig())
        press(state, "ww" + key)
        assert state.quit and not state.command.any()


def test_status_line_shows_the_command():
    state = TeleopState(TeleopConfig())
    press(state, "wwwwwdq")
    line = state.status_line()
    assert "vx +0.50 m/s" in line and "vy -0.10 m/s" in line and "yaw +0.10 rad/s" in line
    assert "\n" not in line


def test_bad_config_is_reported():
    assert TeleopConfig().problems() == []
    assert "rate must be > 0" in TeleopConfig(rate=0.0).problems()[0]
