"""The Go1's handheld remote inside LowState.wirelessRemote: decode, encode, and its sensor_msgs/Joy layout. Pure.

The 40 bytes are the SDK's `xRockerBtnDataStruct` (joystick.h), little-endian (facts: go1_lowlevel_udp.md, last
section): head[2], a uint16 button bit field, then floats lx, rx, ry, L2, ly, then 16 idle bytes.

On /joy (what hw_bridge_node publishes, and config/joy/go1_remote.yaml of joy_teleop reads) the remote follows the
ROS joystick convention of the `joy` package, so that one mapping style serves every controller:
  axes    (JOY_AXES)    0 left stick x, 1 left stick y, 2 right stick x, 3 right stick y, 4 L2 (analog, 0..1);
                        sticks -1..1, +x = stick pushed LEFT, +y = stick pushed UP (the remote's x is + right:
                        negated here), as read: joy_teleop's mapping applies the dead zone, as for every
                        controller (once: the remote's sticks got two when the bridge applied one too).
  buttons (JOY_BUTTONS) 0..15 in the bit order of the field: R1, L1, start, select, R2, L2, F1, F2, A, B, X, Y,
                        up, right, down, left; 1 pressed, 0 released.

A frame no operator's hand can make is refused whole (`read`, by impaired_loco.joystick's limits, joy_teleop's
too): a non-finite stick or one beyond full travel (a corrupt lx of -3e38 must not read as full stick), more than
MAX_BUTTONS buttons at once (a frame of all 16 fired every chord at once), or both ends of the d-pad. It reads as
the remote released: sticks centred, no button.
`ChordPress` is the e-stop on the remote (at once, whatever else is held), `ChordHold` its release: a chord held
alone, on plausible frames, for a while.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from impaired_loco.joystick import AXIS_TOLERANCE, CONTRADICTORY, MAX_BUTTONS

REMOTE_LENGTH: int = 40
BUTTON_NAMES: tuple[str, ...] = (
    "R1", "L1", "start", "select", "R2", "L2", "F1", "F2", "A", "B", "X", "Y", "up", "right", "down", "left",
)
JOY_AXES: tuple[str, ...] = ("left_x", "left_y", "right_x", "right_y", "L2")
JOY_BUTTONS: tuple[str, ...] = BUTTON_NAMES
CHORD_GAP: float = 0.1  # s between two frames beyond which a held chord counts again from the start
_LAYOUT = struct.Struct("<2sH5f16s")  # head, btn, lx, rx, ry, L2, ly, idle


class RemoteError(ValueError):
    """wirelessRemote bytes that are not a remote reading (wrong length)."""


@dataclass(frozen=True)
class RemoteState:
    """One reading of the remote, in the remote's own axes (x + right, y + up)."""

    lx: float = 0.0
    ly: float = 0.0
    rx: float = 0.0
    ry: float = 0.0
    l2: float = 0.0  # analog L2, 0 released .. 1 pressed
    buttons: frozenset[str] = field(default_factory=frozenset)  # names from BUTTON_NAMES that are pressed
    head: bytes = b"\x00\x00"


def _unpack(raw: bytes | bytearray | list[int]) -> tuple:
    """(head, btn, lx, rx, ry, L2, ly, idle) of the 40 bytes; RemoteError for any other length."""
    data = bytes(raw)
    if len(data) != REMOTE_LENGTH:
        raise RemoteError(f"wirelessRemote has {len(data)} bytes, expected {REMOTE_LENGTH}")
    return _LAYOUT.unpack(data)


def decode(raw: bytes | bytearray | list[int]) -> RemoteState:
    """Decode the 40 wirelessRemote bytes. Non-finite floats (a corrupt frame) read as 0: a stick never jumps.

    Raises:
        RemoteError: when `raw` is not 40 bytes.
    """
    head, btn, lx, rx, ry, l2, ly, _idle = _unpack(raw)
    pressed = frozenset(name for bit, name in enumerate(BUTTON_NAMES) if btn >> bit & 1)

    def clean(value: float, low: float) -> float:
        return min(max(value, low), 1.0) if math.isfinite(value) else 0.0

    return RemoteState(clean(lx, -1.0), clean(ly, -1.0), clean(rx, -1.0), clean(ry, -1.0), clean(l2, 0.0),
                       pressed, head)


def frame_problem(raw: bytes | bytearray | list[int]) -> str | None:
    """Why the 40 wirelessRemote bytes are not a reading of a remote in an operator's hand; None when they are.

    Raises:
        RemoteError: when `raw` is not 40 bytes.
    """
    _head, btn, lx, rx, ry, l2, ly, _idle = _unpack(raw)
    for name, value, low in (("lx", lx, -1.0), ("ly", ly, -1.0), ("rx", rx, -1.0), ("ry", ry, -1.0), ("L2", l2, 0.0)):
        if not (math.isfinite(value) and low - AXIS_TOLERANCE <= value <= 1.0 + AXIS_TOLERANCE):
            return f"{name} {value:.3g} outside {low:g}..1"
    pressed = [name for bit, name in enumerate(BUTTON_NAMES) if btn >> bit & 1]
    if len(pressed) > MAX_BUTTONS:
        return f"{len(pressed)} buttons at once ({'+'.join(pressed)}; at most {MAX_BUTTONS})"
    for a, b in CONTRADICTORY:
        if a in pressed and b in pressed:
            return f"{a} and {b} at once"
    return None


def read(raw: bytes | bytearray | list[int]) -> tuple[RemoteState, str | None]:
    """(reading, problem): the decoded frame, or the remote released and why the frame was refused.

    Raises:
        RemoteError: when `raw` is not 40 bytes.
    """
    problem = frame_problem(raw)
    return (RemoteState(), problem) if problem is not None else (decode(raw), None)


class ChordPress:
    """Fires on the first plausible frame in which every button of `chord` is down (others may be too); again
    only once it was let go. A refused frame changes nothing."""

    def __init__(self, chord: frozenset[str]) -> None:
        self.chord = frozenset(chord)
        self._down = False

    def update(self, state: RemoteState | None) -> bool:
        if state is None or not self.chord:
            return False
        down = self.chord <= state.buttons
        fired, self._down = down and not self._down, down
        return fired


class ChordHold:
    """Fires once when exactly `chord` (no other button) has been held for `hold` s of consecutive plausible
    frames; a refused frame, another button or a gap of CHORD_GAP between frames starts the count again, and it
    fires again only after the chord was let go."""

    def __init__(self, chord: frozenset[str], hold: float) -> None:
        self.chord, self.hold = frozenset(chord), hold
        self._since: float | None = None
        self._last = -math.inf
        self._armed = True

    def update(self, state: RemoteState | None, now: float) -> bool:
        """One frame at `now` (s); `state` None for a refused frame. True when the chord fires on it."""
        gap, self._last = now - self._last, now
        if state is None:
            self._since = None
            return False
        if state.buttons != self.chord:
            self._since = None
            if not self.chord <= state.buttons:
                self._armed = True
            return False
        if self._since is None or gap > CHORD_GAP:
            self._since = now
        if self._armed and now - self._since >= self.hold:
            self._armed = False
            return True
        return False


def encode(state: RemoteState) -> bytes:
    """The 40 bytes the robot would send for `state` (the emulator's scripted remote uses this).

    Raises:
        RemoteError: for a button name not in BUTTON_NAMES.
    """
    unknown = set(state.buttons) - set(BUTTON_NAMES)
    if unknown:
        raise RemoteError(f"unknown remote buttons {sorted(unknown)}; valid: {', '.join(BUTTON_NAMES)}")
    btn = sum(1 << bit for bit, name in enumerate(BUTTON_NAMES) if name in state.buttons)
    return _LAYOUT.pack(state.head, btn, state.lx, state.rx, state.ry, state.l2, state.ly, bytes(16))


def to_joy(state: RemoteState) -> tuple[list[float], list[int]]:
    """(axes, buttons) of sensor_msgs/Joy in the JOY_AXES / JOY_BUTTONS order of the module docstring."""
    axes = [-state.lx, state.ly, -state.rx, state.ry, state.l2]
    return [a + 0.0 for a in axes], [int(name in state.buttons) for name in JOY_BUTTONS]  # + 0.0: no -0.0


@dataclass(frozen=True)
class ScriptStep:
    """From `t` seconds on, the remote reads `state` (until the next step)."""

    t: float
    state: RemoteState


def parse_script(entries: list[dict]) -> list[ScriptStep]:
    """A scripted remote from a list of {t, buttons: [names], lx, ly, rx, ry, l2} (YAML or JSON), sorted by t.

    Raises:
        RemoteError: for a missing/negative t, an unknown key or button, or a value outside its range.
    """
    steps = []
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict) or "t" not in entry:
            raise RemoteError(f"remote script entry {i}: expected a mapping with 't', got {entry!r}")
        unknown = set(entry) - {"t", "buttons", "lx", "ly", "rx", "ry", "l2"}
        if unknown:
            raise RemoteError(f"remote script entry {i}: unknown keys {sorted(unknown)}")
        t = float(entry["t"])
        if not (math.isfinite(t) and t >= 0.0):
            raise RemoteError(f"remote script entry {i}: t must be >= 0, got {entry['t']}")
        values = {k: float(entry.get(k, 0.0)) for k in ("lx", "ly", "rx", "ry", "l2")}
        for k, v in values.items():
            low = 0.0 if k == "l2" else -1.0
            if not low <= v <= 1.0:
                raise RemoteError(f"remote script entry {i}: {k} {v} outside {low}..1")
        state = RemoteState(buttons=frozenset(entry.get("buttons", ())), **values)
        encode(state)  # checks the button names
        steps.append(ScriptStep(t, state))
    return sorted(steps, key=lambda s: s.t)


def script_state(steps: list[ScriptStep], t: float) -> RemoteState:
    """What the scripted remote reads at time `t`: the last step at or before it; released before the first."""
    current = RemoteState()
    for step in steps:
        if step.t > t:
            break
        current = step.state
    return current
