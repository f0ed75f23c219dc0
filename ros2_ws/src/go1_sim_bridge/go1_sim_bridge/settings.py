"""Parameters of sim_bridge_node: names, types, defaults and validation, without ROS.

config/sim_bridge.yaml carries the same defaults with a comment each; a test keeps the two equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from impaired_loco import model as go1

from go1_sim_bridge.simulator import INITIAL_POSES


@dataclass
class SimBridgeConfig:
    """Every parameter of the sim bridge, with its default."""

    model_variant: str = "full"  # "full" = the model as written (what the evaluation reports); "training" = simplified
    lockstep: bool = False  # True: advance CONTROL_DECIMATION physics steps per /joint_commands message
    command_timeout: float = 0.1  # s (sim time) without a command before the motors go to damping
    min_solver_iterations: int = 10  # raise the Newton iteration cap to at least this (training has 4: diverges lying)
    viewer: bool = False  # MuJoCo passive viewer window (needs a display)
    video_path: str = ""  # offscreen video: "<dir>" for PNG frames, "<file>.gif" for a GIF; "" = off
    video_every_n_steps: int = 10  # one frame every N physics steps (10 -> 25 frames per sim second)
    video_width: int = 320  # px
    video_height: int = 240  # px
    publish_odom: bool = True  # ground-truth /odom (sim only)
    initial_pose: str = "lying"  # "lying" = on the floor, LYING_JOINT_POS, as a Go1 powers up; "standing" = home key
    realtime_factor: float = 1.0  # sim seconds per wall second (ignored in lock-step)
    state_topics_rate: float = 50.0  # Hz of the standard state topics for tools; 0 = every step
    command_source: str = ""  # the one node whose /joint_commands are taken; "" = the first seen publishing alone
    faults_source: str = "/fault_manager"  # the one node whose /faults are applied (fully qualified name)

    def problems(self) -> list[str]:
        """What is wrong with these values; empty when they are valid."""
        out = []
        if self.model_variant not in go1.VARIANTS:
            out.append(f"model_variant must be one of {', '.join(go1.VARIANTS)}, got '{self.model_variant}'")
        if self.initial_pose not in INITIAL_POSES:
            out.append(f"initial_pose must be one of {', '.join(INITIAL_POSES)}, got '{self.initial_pose}'")
        for name in ("command_timeout", "realtime_factor"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                out.append(f"{name} must be a positive number, got {value}")
        if not (math.isfinite(self.state_topics_rate) and self.state_topics_rate >= 0.0):
            out.append(f"state_topics_rate must be >= 0 Hz (0 = every physics step), got {self.state_topics_rate}")
        for name in ("min_solver_iterations", "video_every_n_steps", "video_width", "video_height"):
            if getattr(self, name) < 1:
                out.append(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("command_source", "faults_source"):
            value = getattr(self, name)
            if not (value.startswith("/") or (name == "command_source" and value == "")):
                out.append(f"{name} must be a fully qualified node name (/fault_manager), got '{value}'")
        if self.video_path and Path(self.video_path).suffix not in ("", ".gif"):
            out.append(f"video_path must be a directory (PNG frames) or a .gif file, got '{self.video_path}'")
        return out
