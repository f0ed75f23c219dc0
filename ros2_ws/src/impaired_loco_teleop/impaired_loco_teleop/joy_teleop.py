"""Joystick teleop logic, free of ROS: any sensor_msgs/Joy -> velocity command and state requests.

A mapping (config/joy/<controller>.yaml) names the controller's buttons and analog triggers by index, picks the
stick axes for vx, vy and yaw rate, the deadman buttons and the chords. Per Joy message `JoyTeleop.update`:
  * velocity: only while a deadman button is held, the mapped axes (dead zone applied) scaled to the bundle's
    command ranges: +1 is the range's upper end, -1 its lower end, so full stick is exactly the largest
    command the policy was trained for. No deadman, or no Joy for `joy_timeout` s: zero.
  * chords: `damp` fires once when its last button goes down while the others are held (a rising edge of "all
    pressed"), whatever else is held: stopping is never delayed. Every other chord needs its buttons pressed
    alone (no other button or trigger) in `chord_frames` messages in a row, and fires once; holding it does not
    repeat. No chord may contain the damp chord.
  * a message no controller in a hand can send is refused whole (`frame_problem`, on impaired_loco.joystick's
    limits, which the hardware bridge checks the Go1 remote's frames against too): a non-finite axis or one
    beyond full travel (|x| > 1 + AXIS_TOLERANCE), a button value other than 0/1, more than MAX_BUTTONS pressed
    at once, both ends of the d-pad. The command goes to zero and no chord fires (a corrupt frame of all 16 remote
    buttons fired damp, stand, walk and estop_reset at once).
Actions (ACTIONS): stand, walk, damp (the policy node's ~/stand, ~/walk, ~/damp); `damp` also latches the
hardware bridge's /estop, as L2+B puts a Go1 in damping on its own firmware. estop_reset calls /estop_reset,
which the hardware bridge takes only where its `inputs.estop_reset_authority` names `service` (simulation, tests):
on the robot the bridge reads the release chord from the Go1 remote itself (go1_remote.yaml binds none).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from impaired_loco.joystick import AXIS_TOLERANCE, CONTRADICTORY, MAX_BUTTONS

ACTIONS: tuple[str, ...] = ("stand", "walk", "damp", "estop_reset")
# Services each action calls, in order; one that is not on the graph is skipped (the sim has no /estop).
ACTION_SERVICES: dict[str, tuple[str, ...]] = {
    "stand": ("/policy_node/stand",),
    "walk": ("/policy_node/walk",),
    "damp": ("/policy_node/damp", "/estop"),
    "estop_reset": ("/estop_reset",),
}
COMMAND_AXES: tuple[str, ...] = ("vx", "vy", "yaw")
PACKAGE: str = "impaired_loco_teleop"
SOURCE_MAPPING_DIR: Path = Path(__file__).resolve().parent.parent / "config" / "joy"


class MappingError(ValueError):
    """A controller mapping that cannot be used; the message says what is wrong."""


@dataclass(frozen=True)
class Trigger:
    """An analog axis read as a button: pressed once past halfway from `rest` to `pressed`."""

    axis: int
    rest: float
    pressed: float

    def is_pressed(self, axes: list[float]) -> bool:
        if self.axis >= len(axes) or not math.isfinite(axes[self.axis]):
            return False
        return (axes[self.axis] - self.rest) / (self.pressed - self.rest) > 0.5


@dataclass(frozen=True)
class AxisMap:
    axis: int
    sign: float = 1.0  # -1 flips the axis


@dataclass(frozen=True)
class JoyMapping:
    """One controller type's layout and the teleop's bindings on it."""

    controller: str
    buttons: dict[str, int]
    triggers: dict[str, Trigger]
    axes: dict[str, AxisMap]  # COMMAND_AXES -> stick axis
    deadman: tuple[str, ...]
    chords: dict[str, tuple[str, ...]]  # action -> buttons held together
    dead_zone: float = 0.1

    @classmethod
    def from_dict(cls, data: dict) -> "JoyMapping":
        """Raises MappingError naming the first problem."""
        try:
            buttons = {str(k): int(v) for k, v in data.get("buttons", {}).items()}
            triggers = {str(k): Trigger(int(v["axis"]), float(v["rest"]), float(v["pressed"]))
                        for k, v in (data.get("triggers") or {}).items()}
            axes = {str(k): AxisMap(int(v["axis"]), float(v.get("sign", 1.0))) for k, v in data["axes"].items()}
            mapping = cls(
                controller=str(data["controller"]), buttons=buttons, triggers=triggers, axes=axes,
                deadman=tuple(data["deadman"]), chords={str(k): tuple(v) for k, v in data["chords"].items()},
                dead_zone=float(data.get("dead_zone", 0.1)),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise MappingError(f"mapping: missing or malformed entry ({type(exc).__name__}: {exc})") from None
        problem = mapping.problem()
        if problem:
            raise MappingError(f"mapping '{mapping.controller}': {problem}")
        return mapping

    def problem(self) -> str | None:
        names = set(self.buttons) | set(self.triggers)
        if set(self.axes) != set(COMMAND_AXES):
            return f"axes must be exactly {', '.join(COMMAND_AXES)}, got {', '.join(sorted(self.axes))}"
        if not self.deadman:
            return "at least one deadman button is needed"
        unknown_actions = set(self.chords) - set(ACTIONS)
        if unknown_actions:
            return f"unknown actions {sorted(unknown_actions)}; valid: {', '.join(ACTIONS)}"
        if "damp" not in self.chords:
            return "a damp chord is required"
        for what, used in [("deadman", self.deadman), *((f"chord {a}", c) for a, c in self.chords.items())]:
            missing = [b for b in used if b not in names]
            if missing:
                return f"{what} uses unknown buttons {missing}; known: {', '.join(sorted(names))}"
            if what.startswith("chord") and len(used) < 2:
                return f"{what} must hold at least two buttons (a stray press must not change state)"
        chords = list(self.chords.values())
        if len({frozenset(c) for c in chords}) != len(chords):
            return "two actions share the same chord"
        damp = set(self.chords["damp"])
        for action, chord in self.chords.items():
            if action != "damp" and damp <= set(chord):
                return f"chord {action} contains the damp chord: pressing it would damp first"
        if not 0.0 <= self.dead_zone < 1.0:
            return f"dead_zone must be in [0, 1), got {self.dead_zone}"
        if any(t.rest == t.pressed for t in self.triggers.values()):
            return "a trigger's rest and pressed values must differ"
        return None


def mapping_dir() -> Path:
    """Installed mappings (<share>/impaired_loco_teleop/config/joy), else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory

        installed = Path(get_package_share_directory(PACKAGE)) / "config" / "joy"
    except (ImportError, LookupError):
        return SOURCE_MAPPING_DIR
    return installed if installed.is_dir() else SOURCE_MAPPING_DIR


def load_mapping(name_or_path: str) -> JoyMapping:
    """A mapping by controller name (config/joy/<name>.yaml: go1_remote, xbox, playstation) or file path.

    Raises:
        MappingError: unknown name, unreadable file, or an invalid mapping.
    """
    path = Path(name_or_path).expanduser()
    if not path.is_file():
        path = mapping_dir() / f"{name_or_path}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in mapping_dir().glob("*.yaml"))
        raise MappingError(f"no joystick mapping '{name_or_path}'; known: {', '.join(known)} (or a YAML path)")
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise MappingError(f"cannot read {path}: {exc}") from None
    return JoyMapping.from_dict(data)


def dead_zone(value: float, zone: float) -> float:
    """0 inside +-zone, rescaled outside it so that the output still spans -1..1 without a step."""
    if not math.isfinite(value) or abs(value) <= zone:
        return 0.0
    return math.copysign(min((abs(value) - zone) / (1.0 - zone), 1.0), value)


@dataclass
class JoyOutput:
    command: np.ndarray  # (3,) vx m/s, vy m/s, yaw rad/s
    actions: list[str]  # actions whose chord fired on this message
    deadman: bool
    refused: str | None = None  # why the message was refused (frame_problem), if it was


@dataclass
class JoyTeleop:
    """Joy messages in, a velocity command and chord actions out. Times in s on the caller's clock."""

    mapping: JoyMapping
    command_ranges: np.ndarray  # (3, 2): [low, high] of vx, vy, yaw (the bundle's)
    joy_timeout: float = 0.5
    chord_frames: int = 3
    _held: frozenset[str] = field(default_factory=frozenset)
    _streak: int = 0  # messages in a row, plausible, with the same buttons pressed
    _fired: set[str] = field(default_factory=set)  # actions fired whose chord has not been let go since
    _command: np.ndarray = field(default_factory=lambda: np.zeros(3))
    _deadman: bool = False
    _last_joy: float = -math.inf

    def pressed(self, axes: list[float], buttons: list[int]) -> frozenset[str]:
        """Names of the buttons and triggers pressed in one Joy message (out-of-range indices: released)."""
        names = {n for n, i in self.mapping.buttons.items() if i < len(buttons) and buttons[i]}
        names |= {n for n, t in self.mapping.triggers.items() if t.is_pressed(axes)}
        return frozenset(names)

    def scale(self, stick: np.ndarray) -> np.ndarray:
        """Sticks in -1..1 -> command: + toward the range's upper end, - toward its lower end."""
        low, high = self.command_ranges[:, 0], self.command_ranges[:, 1]
        return np.where(stick >= 0.0, stick * np.maximum(high, 0.0), -stick * np.minimum(low, 0.0))

    def frame_problem(self, axes: list[float], buttons: list[int]) -> str | None:
        """Why one Joy message is not from a controller in an operator's hand; None when it could be."""
        for i, value in enumerate(axes):
            if not (math.isfinite(value) and abs(value) <= 1.0 + AXIS_TOLERANCE):
                return f"axis {i} is {value:.3g} (outside -1..1)"
        odd = [i for i, b in enumerate(buttons) if b not in (0, 1)]
        if odd:
            return f"button {odd[0]} is {buttons[odd[0]]} (0 or 1)"
        pressed = sum(buttons) + sum(1 for t in self.mapping.triggers.values() if t.is_pressed(axes))
        if pressed > MAX_BUTTONS:
            return f"{pressed} buttons and triggers pressed at once (at most {MAX_BUTTONS})"
        held = self.pressed(axes, buttons)
        for a, b in CONTRADICTORY:
            if a in held and b in held:
                return f"{a} and {b} pressed at once"
        return None

    def refuse(self, now: float) -> None:
        """A message that is not taken (implausible, or not from the source followed): zero, no chord."""
        self._command, self._deadman, self._streak = np.zeros(3), False, 0
        self._last_joy = now

    def _actions(self, held: frozenset[str]) -> list[str]:
        self._streak = self._streak + 1 if held == self._held and self._streak > 0 else 1
        self._held = held
        actions = []
        for action, chord in self.mapping.chords.items():
            chord = frozenset(chord)
            if not chord <= held:
                self._fired.discard(action)
                continue
            ready = action == "damp" or (held == chord and self._streak >= self.chord_frames)
            if ready and action not in self._fired:
                self._fired.add(action)
                actions.append(action)
        return actions

    def update(self, axes: list[float], buttons: list[int], now: float) -> JoyOutput:
        problem = self.frame_problem(axes, buttons)
        if problem is not None:
            self.refuse(now)
            return JoyOutput(np.zeros(3), [], False, problem)
        held = self.pressed(axes, buttons)
        actions = self._actions(held)
        self._deadman = any(b in held for b in self.mapping.deadman)
        stick = np.array([
            m.sign * dead_zone(axes[m.axis], self.mapping.dead_zone) if m.axis < len(axes) else 0.0
            for m in (self.mapping.axes[name] for name in COMMAND_AXES)
        ])
        self._command = self.scale(np.clip(stick, -1.0, 1.0)) if self._deadman else np.zeros(3)
        self._last_joy = now
        return JoyOutput(self._command.copy(), actions, self._deadman)

    def command(self, now: float) -> np.ndarray:
        """The command to publish now: zero once the joystick has been silent for `joy_timeout`."""
        if now - self._last_joy > self.joy_timeout:
            return np.zeros(3)
        return self._command.copy()


@dataclass
class JoyTeleopConfig:
    """Parameters of joy_teleop; config/joy_teleop.yaml carries the same defaults."""

    mapping: str = "xbox"  # controller: go1_remote, xbox, playstation (config/joy/<name>.yaml) or a YAML path
    policy: str = "go1_fault_aware"  # bundle whose command ranges full stick reaches (metadata.json only)
    rate: float = 20.0  # Hz at which /cmd_vel is published (the policy node zeroes it after 0.5 s without)
    joy_timeout: float = 0.5  # s without /joy before the command is zero (a joystick that died stops the robot)
    joy_source: str = ""  # node whose /joy is followed (/hw_bridge, /gamepad_node); "" = the first seen alone
    chord_frames: int = 3  # /joy messages in a row a chord other than damp must be held alone before it fires

    def problems(self) -> list[str]:
        names = ("rate", "joy_timeout")
        out = [f"{n} must be > 0, got {getattr(self, n)}" for n in names if not getattr(self, n) > 0.0]
        if not self.mapping.strip():
            out.append("mapping must name a controller (go1_remote, xbox, playstation) or a YAML file")
        if self.joy_source and not self.joy_source.startswith("/"):
            out.append(f"joy_source must be a fully qualified node name (/hw_bridge) or empty, got '{self.joy_source}'")
        if not 1 <= self.chord_frames <= 50:
            out.append(f"chord_frames must be 1 to 50, got {self.chord_frames}")
        return out


def bundle_command_ranges(policy: str) -> np.ndarray:
    """(3, 2) command ranges of a bundle the policy node would load (no model loaded).

    Raises:
        MappingError: when the bundle or its ranges cannot be read.
    """
    from impaired_loco.policy_bundle import BundleError, read_command_ranges

    try:
        return read_command_ranges(policy)[0]
    except BundleError as exc:
        raise MappingError(f"command ranges of policy '{policy}': {exc}") from None
