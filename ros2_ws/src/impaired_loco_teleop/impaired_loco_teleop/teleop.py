"""Keyboard teleop logic, free of ROS and of the terminal: keys -> velocity command, and its status line."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# key -> (command index, direction); index 0 vx, 1 vy, 2 yaw rate.
KEY_STEPS: dict[str, tuple[int, float]] = {
    "w": (0, +1.0), "s": (0, -1.0),  # forward / backward
    "a": (1, +1.0), "d": (1, -1.0),  # left / right (REP-103: +y is left)
    "q": (2, +1.0), "e": (2, -1.0),  # turn left / right (counter-clockwise is +)
}
STOP_KEYS = (" ",)
QUIT_KEYS = ("x", "\x03", "\x04")  # x, Ctrl-C, Ctrl-D
HELP = "w/s vx  a/d vy  q/e yaw  space stop  x quit"


@dataclass
class TeleopConfig:
    """Parameters of teleop_keyboard; config/teleop_keyboard.yaml carries the same defaults."""

    linear_step: float = 0.1  # m/s per key press
    yaw_step: float = 0.1  # rad/s per key press
    max_linear: float = 1.5  # m/s; the policy node clamps further to its bundle's command ranges
    max_yaw: float = 1.0  # rad/s
    rate: float = 10.0  # Hz at which /cmd_vel is published (the policy node zeroes it after 0.5 s without)

    def problems(self) -> list[str]:
        names = ("linear_step", "yaw_step", "max_linear", "max_yaw", "rate")
        return [f"{name} must be > 0, got {getattr(self, name)}" for name in names if not getattr(self, name) > 0.0]


@dataclass
class TeleopState:
    config: TeleopConfig
    command: np.ndarray = field(default_factory=lambda: np.zeros(3))
    quit: bool = False

    def press(self, key: str) -> None:
        """Apply one key; unknown keys do nothing."""
        key = key.lower() if key.isalpha() else key
        if key in QUIT_KEYS:
            self.quit = True
            self.command[:] = 0.0
        elif key in STOP_KEYS:
            self.command[:] = 0.0
        elif key in KEY_STEPS:
            index, direction = KEY_STEPS[key]
            step = self.config.yaw_step if index == 2 else self.config.linear_step
            limit = self.config.max_yaw if index == 2 else self.config.max_linear
            # Round to the step grid so repeated presses land on 0.0 exactly, not on 1e-17, and 0.3 on 0.3.
            value = round(round((self.command[index] + direction * step) / step) * step, 9)
            self.command[index] = float(np.clip(value, -limit, limit))

    def status_line(self) -> str:
        vx, vy, yaw = self.command
        return f"vx {vx:+.2f} m/s  vy {vy:+.2f} m/s  yaw {yaw:+.2f} rad/s   [{HELP}]"
