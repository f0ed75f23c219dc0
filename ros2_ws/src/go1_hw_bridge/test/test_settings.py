"""Parameters: the YAML carries exactly the declared defaults; values are validated as a whole."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from impaired_loco_ros.parameters import dotted_names

from go1_hw_bridge import settings
from go1_hw_bridge.errors import ConfigError

YAML = Path(__file__).resolve().parents[1] / "config" / "hw_bridge.yaml"
REAL_GO1_YAML = YAML.with_name("hw_bridge_real_go1.yaml")


def test_yaml_defaults_equal_the_declared_ones():
    params = dotted_names(yaml.safe_load(YAML.read_text())["hw_bridge"]["ros__parameters"])
    declared = settings.defaults()
    assert params.keys() == declared.keys()
    for name, value in declared.items():
        assert params[name] == value and type(params[name]) is type(value), name


def test_the_real_go1_overlay_names_known_parameters_with_valid_values(monkeypatch):
    overlay = dotted_names(yaml.safe_load(REAL_GO1_YAML.read_text())["hw_bridge"]["ros__parameters"])
    monkeypatch.setattr(settings.LoopConfig.__module__ + ".os.cpu_count", lambda: 4)  # a Go1 computer's cores
    config = settings.from_parameters(overlay)  # unknown names and invalid values raise
    assert config.loop.cpu == 3 and config.loop.realtime_priority == 80 and config.safety.torque_limit_scale == 0.3


def test_defaults_are_valid_and_safe():
    config = settings.from_parameters({})
    assert config.transport == "udp" and config.safety.clamp_positions
    assert config.udp.robot_ip == "192.168.123.10" and config.udp.robot_port == 8007 and config.udp.local_port == 8080
    assert config.supervisor.command_timeout == 0.1


def test_values_are_validated_together():
    with pytest.raises(ConfigError, match="unknown parameters: safety.off"):
        settings.from_parameters({"safety.off": True})
    with pytest.raises(ConfigError) as err:
        settings.from_parameters({"safety.torque_limit_scale": 3.0, "supervisor.command_timeout": -1.0})
    assert "torque_limit_scale" in str(err.value) and "command_timeout" in str(err.value)
    with pytest.raises(ConfigError, match="transport"):
        settings.from_parameters({"transport": "serial"})
    # A CAN layout is only checked when the CAN transport is used.
    assert settings.from_parameters({"can.motor_ids": [1] * 12}).transport == "udp"
    with pytest.raises(ConfigError, match="motor_ids"):
        settings.from_parameters({"transport": "can", "can.motor_ids": [1] * 12})
    config = settings.from_parameters({"transport": "can", "can.channels": ["vcan0"], "can.joint_bus": [0] * 12,
                                       "can.motor_ids": list(range(1, 13))})
    assert config.can.channels == ("vcan0",) and config.can.motor_ids == tuple(range(1, 13))
