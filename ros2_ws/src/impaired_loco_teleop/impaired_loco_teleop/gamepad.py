"""Linux gamepad events (evdev InputEvents) -> sensor_msgs/Joy axes and buttons, free of ROS and of devices.

The output has the layout of the standard `joy` package's game_controller_node (SDL2), so that the xbox and
playstation mappings of joy_teleop serve both:
  buttons 0 A/cross, 1 B/circle, 2 X/square, 3 Y/triangle, 4 back/share, 5 guide/PS, 6 start/options,
          7 left stick, 8 right stick, 9 LB/L1, 10 RB/R1, 11 dpad up, 12 down, 13 left, 14 right;
  axes    0 left x, 1 left y, 2 right x, 3 right y (-1..1, + = pushed left / up), 4 LT/L2, 5 RT/R2
          (0 released .. -1 pressed).
Axes are scaled with the device's own range (absinfo min/max). A frame is complete at each SYN_REPORT; a
SYN_DROPPED (the kernel's buffer overflowed) releases everything until the next report, rather than keep a
button that may have been let go meanwhile.

Kernel drivers name the two upper face buttons differently: xpad (Xbox) sends BTN_X (= BTN_NORTH) for the left
button X, hid-playstation sends BTN_NORTH for the top button triangle. `LAYOUTS` holds both; `layout_for`
picks one from the device name.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from evdev import ecodes as e

NUM_BUTTONS: int = 15
NUM_AXES: int = 6
STICKS: dict[int, int] = {e.ABS_X: 0, e.ABS_Y: 1, e.ABS_RX: 2, e.ABS_RY: 3}
TRIGGERS: dict[int, int] = {e.ABS_Z: 4, e.ABS_RZ: 5}
_COMMON: dict[int, int] = {
    e.BTN_SOUTH: 0, e.BTN_EAST: 1, e.BTN_SELECT: 4, e.BTN_MODE: 5, e.BTN_START: 6, e.BTN_THUMBL: 7,
    e.BTN_THUMBR: 8, e.BTN_TL: 9, e.BTN_TR: 10, e.BTN_DPAD_UP: 11, e.BTN_DPAD_DOWN: 12, e.BTN_DPAD_LEFT: 13,
    e.BTN_DPAD_RIGHT: 14,
}
LAYOUTS: dict[str, dict[int, int]] = {
    "xbox": {**_COMMON, e.BTN_NORTH: 2, e.BTN_WEST: 3},
    "playstation": {**_COMMON, e.BTN_WEST: 2, e.BTN_NORTH: 3},
}
HAT_BUTTONS: dict[int, tuple[int, int]] = {e.ABS_HAT0X: (13, 14), e.ABS_HAT0Y: (11, 12)}  # (negative, positive)
_PLAYSTATION_NAMES = ("sony", "playstation", "dualsense", "dualshock", "wireless controller")


def layout_for(device_name: str) -> str:
    """'playstation' for Sony pads (by name), else 'xbox' (xpad and most others follow it)."""
    lowered = device_name.lower()
    return "playstation" if any(n in lowered for n in _PLAYSTATION_NAMES) else "xbox"


@dataclass(frozen=True)
class AxisRange:
    minimum: int
    maximum: int


def is_gamepad(capabilities: dict[int, list]) -> bool:
    """True for a device with gamepad buttons and at least one stick (evdev `capabilities()` layout)."""
    keys = set(capabilities.get(e.EV_KEY, []))
    axes = {code if isinstance(code, int) else code[0] for code in capabilities.get(e.EV_ABS, [])}
    return e.BTN_SOUTH in keys and bool(axes & set(STICKS))


@dataclass
class GamepadDecoder:
    """Feed InputEvents (anything with .type, .code, .value) in order; `joy()` is the state after the last report."""

    ranges: dict[int, AxisRange]  # ABS code -> the device's range
    layout: str = "xbox"
    _axes: list[float] = field(default_factory=lambda: [0.0] * NUM_AXES)
    _buttons: list[int] = field(default_factory=lambda: [0] * NUM_BUTTONS)
    _report: tuple[list[float], list[int]] = field(default_factory=lambda: ([0.0] * NUM_AXES, [0] * NUM_BUTTONS))
    _dropped: bool = False

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ValueError(f"unknown gamepad layout '{self.layout}'; valid: {', '.join(LAYOUTS)}")
        self._keys = LAYOUTS[self.layout]

    def _scaled(self, code: int, value: int) -> float:
        r = self.ranges.get(code)
        if r is None or r.maximum <= r.minimum:
            return 0.0
        unit = min(max((value - r.minimum) / (r.maximum - r.minimum), 0.0), 1.0)  # 0..1
        if code in TRIGGERS:
            return -unit + 0.0
        return -(2.0 * unit - 1.0) + 0.0  # joy convention: + left / up; evdev: + right / down

    def feed(self, event) -> bool:
        """Apply one event; True when it completed a report (the Joy state changed and can be published)."""
        if event.type == e.EV_SYN:
            if event.code == e.SYN_DROPPED:
                self._dropped = True
                return False
            if event.code != e.SYN_REPORT:
                return False
            if self._dropped:  # what came before the overflow is unreliable: release all once
                self._dropped = False
                self._axes, self._buttons = [0.0] * NUM_AXES, [0] * NUM_BUTTONS
                self._report = (list(self._axes), list(self._buttons))
                return True
            self._report = (list(self._axes), list(self._buttons))
            return True
        if self._dropped:
            return False
        if event.type == e.EV_KEY and event.code in self._keys:
            self._buttons[self._keys[event.code]] = int(event.value != 0)  # 2 = autorepeat: still pressed
        elif event.type == e.EV_ABS:
            if event.code in STICKS:
                self._axes[STICKS[event.code]] = self._scaled(event.code, event.value)
            elif event.code in TRIGGERS:
                self._axes[TRIGGERS[event.code]] = self._scaled(event.code, event.value)
            elif event.code in HAT_BUTTONS:
                negative, positive = HAT_BUTTONS[event.code]
                self._buttons[negative], self._buttons[positive] = int(event.value < 0), int(event.value > 0)
        return False

    def joy(self) -> tuple[list[float], list[int]]:
        """(axes, buttons) as of the last SYN_REPORT."""
        return list(self._report[0]), list(self._report[1])


# --- recordings: a gamepad's event stream in a file, replayed through the same decoder -------------------------
# JSON lines: a header {"device": name, "layout": ..., "absinfo": {code: [min, max]}}, then one event per line,
# [sec, usec, type, code, value] as the kernel stamped it.


def write_recording(path, device: str, layout: str, ranges: dict[int, AxisRange], events) -> None:
    """Write a header and `events` (InputEvents) to `path`."""
    import json

    with open(path, "w") as fh:
        header = {"device": device, "layout": layout,
                  "absinfo": {str(c): [r.minimum, r.maximum] for c, r in ranges.items()}}
        fh.write(json.dumps(header) + "\n")
        for ev in events:
            fh.write(json.dumps([ev.sec, ev.usec, ev.type, ev.code, ev.value]) + "\n")


def read_recording(path) -> tuple[dict, dict[int, AxisRange], list]:
    """(header, axis ranges, evdev InputEvents) of a recording.

    Raises:
        ValueError: for a file that is not a recording (says which line).
    """
    import json

    from evdev import InputEvent

    with open(path) as fh:
        lines = [line for line in fh if line.strip()]
    if not lines:
        raise ValueError(f"{path}: empty gamepad recording")
    try:
        header = json.loads(lines[0])
        ranges = {int(c): AxisRange(int(lo), int(hi)) for c, (lo, hi) in header["absinfo"].items()}
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: line 1 is not a recording header ({exc})") from None
    events = []
    for number, line in enumerate(lines[1:], start=2):
        try:
            sec, usec, etype, code, value = (int(v) for v in json.loads(line))
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{path}: line {number} is not [sec, usec, type, code, value] ({exc})") from None
        events.append(InputEvent(sec, usec, etype, code, value))
    return header, ranges, events
