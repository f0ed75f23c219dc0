"""What a joystick in an operator's hand can send: the limits a frame is checked against before it is read. No ROS.

One set for every reader of a joystick: the hardware bridge reading the Go1's remote from LowState
(go1_hw_bridge.remote) and joy_teleop reading any sensor_msgs/Joy. A frame outside them is refused whole (the
command goes to zero, no chord fires): a corrupt frame of all 16 remote buttons once fired damp, stand, walk and
estop_reset at once, and a corrupt stick of -3e38 must not read as full stick.
"""

from __future__ import annotations

AXIS_TOLERANCE: float = 0.05  # beyond full travel a stick may read (calibration) before the frame is refused
MAX_BUTTONS: int = 4  # pressed at once (buttons and triggers): a deadman and a chord of three at most
CONTRADICTORY: tuple[tuple[str, str], ...] = (("up", "down"), ("left", "right"))  # one d-pad rocker each: not both
