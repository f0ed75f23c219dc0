"""The fault manager's configuration: its YAML file and the node's declared defaults are the same."""

from dataclasses import asdict
from pathlib import Path

import yaml

from impaired_loco_controller.fault_manager_node import FaultManagerConfig

CONFIG = Path(__file__).resolve().parents[1] / "config"


def test_node_yaml_defaults_equal_the_code():
    fault_manager = yaml.safe_load((CONFIG / "fault_manager.yaml").read_text())["fault_manager"]["ros__parameters"]
    assert fault_manager == asdict(FaultManagerConfig())
    assert FaultManagerConfig(publish_period=0.0).problems()
