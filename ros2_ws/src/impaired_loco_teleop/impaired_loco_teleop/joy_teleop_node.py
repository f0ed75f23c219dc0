"""joy_teleop: drive with any joystick on /joy (sensor_msgs/Joy) -> /cmd_vel, button chords -> state requests.

Thin ROS wiring around impaired_loco_teleop.joy_teleop (the mapping, deadman and chord logic, tested without
ROS). /joy comes from hw_bridge_node (the Go1 remote), gamepad_node (evdev, pip world) or the standard `joy`
package's game_controller_node (full install). /cmd_vel is published at `rate`: the stick command while the
deadman is held, zero otherwise and once /joy goes quiet. A chord calls its services (joy_teleop.ACTION_SERVICES)
without blocking the node; a service that is not on the graph is skipped and said once.
/joy is taken from one node only, by name (`joy_source`, or the first seen publishing alone: impaired_loco_ros.sources);
while another publishes too, or a message is implausible, the command is zero and no chord fires, counted and
logged at most once a second per cause.
"""

from __future__ import annotations

import sys
import time

from geometry_msgs.msg import Twist
from impaired_loco_ros.node_main import StartupError, run_node
from impaired_loco_ros.parameters import declare_settings
from impaired_loco_ros.qos import RELIABLE_QOS, SENSOR_QOS
from impaired_loco_ros.sources import NamedSource
from rclpy.node import Node
from sensor_msgs.msg import Joy
from std_srvs.srv import Trigger

from impaired_loco.refusals import RefusalLog

from impaired_loco_teleop.joy_teleop import (
    ACTION_SERVICES,
    JoyTeleop,
    JoyTeleopConfig,
    MappingError,
    bundle_command_ranges,
    load_mapping,
)


class JoyTeleopNode(Node):
    def __init__(self, **node_kwargs) -> None:
        """`node_kwargs` go to rclpy's Node (context, parameter_overrides: tests run the node in-process)."""
        super().__init__("joy_teleop", **node_kwargs)
        self.config = declare_settings(self, JoyTeleopConfig)
        problems = self.config.problems()
        if problems:
            raise StartupError("invalid parameters: " + "; ".join(problems))
        try:
            mapping = load_mapping(self.config.mapping)
            ranges = bundle_command_ranges(self.config.policy)
        except MappingError as exc:
            raise StartupError(str(exc)) from None
        self.teleop = JoyTeleop(mapping, ranges, self.config.joy_timeout, self.config.chord_frames)
        self.source = NamedSource(self, "/joy", self.config.joy_source)
        self.refusals = RefusalLog("/joy")
        self._pub = self.create_publisher(Twist, "/cmd_vel", RELIABLE_QOS)
        # Best effort receives from reliable publishers too (the `joy` package's, the bridge's, gamepad_node's).
        self.create_subscription(Joy, "/joy", self._on_joy, SENSOR_QOS)
        self._action_clients = {name: self.create_client(Trigger, name) for names in ACTION_SERVICES.values()
                         for name in names}
        self._said_missing: set[str] = set()
        self._deadman = False
        self.create_timer(1.0 / self.config.rate, self._publish)
        chords = ", ".join(f"{a} = {'+'.join(c)}" for a, c in mapping.chords.items())
        self.get_logger().info(
            f"mapping '{mapping.controller}': hold {' or '.join(mapping.deadman)} to drive; {chords}; full stick "
            f"= vx {ranges[0].tolist()} m/s, vy {ranges[1].tolist()} m/s, yaw {ranges[2].tolist()} rad/s"
        )

    def _on_joy(self, msg: Joy, info: dict) -> None:
        now = time.monotonic()
        learning = not self.source.gate.expected
        refused = self.source.admit(info)
        if refused is not None:
            self.teleop.refuse(now)
            self._refused(*refused)
            return
        if learning:
            self.get_logger().info(f"following /joy from {self.source.gate.expected} (the first publisher seen)")
        out = self.teleop.update(list(msg.axes), list(msg.buttons), now)
        if out.refused is not None:
            self._refused("implausible", out.refused)
        if out.deadman != self._deadman:
            self._deadman = out.deadman
            self.get_logger().info("deadman held: driving" if out.deadman else "deadman released: zero command")
        for action in out.actions:
            self._call(action)

    def _call(self, action: str) -> None:
        self.get_logger().info(f"chord: {action}")
        for name in ACTION_SERVICES[action]:
            client = self._action_clients[name]
            if not client.service_is_ready():
                if name not in self._said_missing:
                    self._said_missing.add(name)
                    self.get_logger().info(f"{name} is not on the graph: skipped (said once)")
                continue
            future = client.call_async(Trigger.Request())
            future.add_done_callback(lambda f, n=name: self._answered(n, f))

    def _answered(self, name: str, future) -> None:
        response = future.result()
        if response is None:
            self.get_logger().warning(f"{name}: no answer")
        elif response.success:
            self.get_logger().info(f"{name}: {response.message}")
        else:
            self.get_logger().warning(f"{name} refused: {response.message}")

    def _publish(self) -> None:
        vx, vy, yaw = (float(v) for v in self.teleop.command(time.monotonic()))
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = vx, vy, yaw
        self._pub.publish(msg)

    def _refused(self, cause: str, message: str) -> None:
        if self._deadman:
            self._deadman = False
            self.get_logger().info("deadman released: zero command")
        line = self.refusals.note(cause, message)
        if line is not None:
            self.get_logger().warning(line)

    def close(self) -> None:
        self._pub.publish(Twist())  # zero on the way out: the robot stops now, not after the policy's timeout
        if self.refusals.totals:
            counts = ", ".join(f"{cause} {n}" for cause, n in sorted(self.refusals.totals.items()))
            self.get_logger().info(f"refused /joy messages: {counts}")


def main(args: list[str] | None = None) -> int:
    return run_node("joy_teleop", JoyTeleopNode, args)


if __name__ == "__main__":
    sys.exit(main())
