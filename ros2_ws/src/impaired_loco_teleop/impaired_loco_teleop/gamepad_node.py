"""gamepad_node: a Linux gamepad (evdev) -> /joy (sensor_msgs/Joy), for the pip world where the `joy` package is
not available. On a full ROS install the `joy` package's game_controller_node does the same with the same layout.

Events are read on their own thread and decoded by impaired_loco_teleop.gamepad (the layout is documented
there); /joy goes out at each complete report and repeats at `rate`. `replay` plays a recording through the very
same decoding path (the end-to-end tests drive the robot that way); `record` writes one while reading a device.
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import evdev
from evdev import ecodes
from impaired_loco_ros.node_main import StartupError, run_node
from impaired_loco_ros.parameters import declare_settings
from impaired_loco_ros.qos import RELIABLE_QOS
from rclpy.node import Node
from sensor_msgs.msg import Joy

from impaired_loco_teleop.gamepad import (
    LAYOUTS,
    AxisRange,
    GamepadDecoder,
    is_gamepad,
    layout_for,
    read_recording,
    write_recording,
)

FRAME_ID = "gamepad"


@dataclass
class GamepadConfig:
    """Parameters of gamepad_node; config/gamepad_node.yaml carries the same defaults."""

    device: str = ""  # /dev/input/eventN; "" = the first gamepad found
    layout: str = "auto"  # xbox, playstation, or auto (by device name)
    rate: float = 20.0  # Hz of /joy repeats while nothing changes; 0 = on changes only
    replay: str = ""  # a recording to play instead of a device
    record: str = ""  # write the device's events to this recording

    def problems(self) -> list[str]:
        out = []
        if self.layout not in (*LAYOUTS, "auto"):
            out.append(f"layout must be one of {', '.join(LAYOUTS)}, auto; got '{self.layout}'")
        if not self.rate >= 0.0:
            out.append(f"rate must be >= 0, got {self.rate}")
        if self.replay and self.record:
            out.append("replay and record exclude each other")
        return out


def find_gamepad(path: str):
    """The evdev InputDevice at `path`, or the first gamepad. Raises StartupError with what to do when none."""
    hint = ("plug a gamepad in (USB or paired over Bluetooth), give this user read access to /dev/input/event* "
            "(e.g. the 'input' group), or name it with device:=/dev/input/eventN; to run without one, "
            "replay a recording with replay:=FILE")
    if path:
        try:
            return evdev.InputDevice(path)
        except OSError as exc:
            raise StartupError(f"cannot open gamepad {path}: {exc.strerror}; {hint}") from None
    if not Path("/dev/input").is_dir():
        raise StartupError(f"no gamepad found: this machine has no /dev/input (no input devices at all); {hint}")
    unreadable = []
    for candidate in evdev.list_devices():
        try:
            device = evdev.InputDevice(candidate)
        except OSError:
            unreadable.append(candidate)
            continue
        if is_gamepad(device.capabilities()):
            return device
        device.close()
    extra = f" ({len(unreadable)} event devices could not be opened: permissions?)" if unreadable else ""
    raise StartupError(f"no gamepad found among the input devices{extra}; {hint}")


class GamepadNode(Node):
    def __init__(self, **node_kwargs) -> None:
        """`node_kwargs` go to rclpy's Node (context, parameter_overrides: tests run the node in-process)."""
        super().__init__("gamepad_node", **node_kwargs)
        self.config = declare_settings(self, GamepadConfig)
        problems = self.config.problems()
        if problems:
            raise StartupError("invalid parameters: " + "; ".join(problems))
        self._device = None
        if self.config.replay:
            try:
                header, ranges, self._events = read_recording(self.config.replay)
            except (OSError, ValueError) as exc:
                raise StartupError(f"replay: {exc}") from None
            name = str(header.get("device", "recording"))
            layout = str(header.get("layout", layout_for(name)))
            source = f"replaying {len(self._events)} events of '{name}' from {self.config.replay}"
        else:
            self._device = find_gamepad(self.config.device)
            name = self._device.name
            absinfo = self._device.capabilities(absinfo=True).get(ecodes.EV_ABS, [])
            ranges = {code: AxisRange(info.min, info.max) for code, info in absinfo if info is not None}
            layout = layout_for(name)
            source = f"reading '{name}' at {self._device.path}"
        if self.config.layout != "auto":
            layout = self.config.layout
        self._ranges = ranges
        self._layout = layout
        self.decoder = GamepadDecoder(ranges, layout)
        self._lock = threading.Lock()
        self._pub = self.create_publisher(Joy, "/joy", RELIABLE_QOS)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name="gamepad", daemon=True)
        if self.config.rate > 0.0:
            self.create_timer(1.0 / self.config.rate, self._publish)
        self.get_logger().info(f"{source}, layout {layout}; publishing /joy")
        self._thread.start()

    def _feed(self, event) -> None:
        with self._lock:
            report = self.decoder.feed(event)
        if report:
            self._publish()

    def _read(self) -> None:
        try:
            if self._device is None:
                self._replay()
            else:
                self._read_device()
        except Exception as exc:  # the device went away (unplugged, out of range): /joy stops, joy_teleop zeroes
            if not self._stop.is_set():
                self.get_logger().error(f"gamepad stopped: {type(exc).__name__}: {exc}; /joy stops")

    def _replay(self) -> None:
        if not self._events:
            return
        start, first = time.monotonic(), self._events[0].timestamp()
        for event in self._events:
            delay = start + (event.timestamp() - first) - time.monotonic()
            if delay > 0.0 and self._stop.wait(delay):
                return
            self._feed(event)
        self.get_logger().info("replay finished")

    def _read_device(self) -> None:
        recorded = [] if self.config.record else None
        try:
            for event in self._device.read_loop():
                if self._stop.is_set():
                    break
                if recorded is not None:
                    recorded.append(event)
                self._feed(event)
        finally:
            if recorded is not None:
                write_recording(self.config.record, self._device.name, self._layout, self._ranges, recorded)
                self.get_logger().info(f"wrote {len(recorded)} events to {self.config.record}")

    def _publish(self) -> None:
        with self._lock:
            axes, buttons = self.decoder.joy()
        msg = Joy(axes=axes, buttons=buttons)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = FRAME_ID
        try:
            self._pub.publish(msg)
        except Exception:
            if self.context.ok():
                raise

    def close(self) -> None:
        self._stop.set()
        if self._device is not None:
            self._device.close()  # ends read_loop
        self._thread.join(timeout=1.0)


def main(args: list[str] | None = None) -> int:
    return run_node("gamepad_node", GamepadNode, args)


if __name__ == "__main__":
    sys.exit(main())
