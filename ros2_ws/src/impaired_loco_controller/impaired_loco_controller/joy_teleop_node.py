"""joy_teleop: drive with any joystick on /joy (sensor_msgs/Joy) -> /cmd_vel, button chords -> state requests.

Thin ROS wiring around impaired_loco_controller.joy_teleop (the mapping, deadman and chord logic, tested without
ROS). /joy comes from hw_bridge_node (the Go1 remote), gamepad_node (evdev, pip world) or the standard `joy`
package's game_controller_node (full install). /cmd_vel is published at `rate`: the stick command while the
deadman is held, zero otherwise and once /joy goes quiet. A chord calls its services (joy_teleop.ACTION_SERVICES)
without blocking the node; a service that is not on the graph is skipped and said once.
"""

from __future__ import annotations

import sys
import time

from geometry_msgs.msg import Twist
from impaired_loco_ros.node_main import StartupError, run_node
from impaired_loco_ros.qos import RELIABLE_QOS, SENSOR_QOS
from rclpy.node import Node
from sensor_msgs.msg import Joy
from std_srvs.srv import Trigger

from impaired_loco_controller.joy_teleop import (
    ACTION_SERVICES,
    JoyTeleop,
    JoyTeleopConfig,
    MappingError,
    bundle_command_ranges,
    load_mapping,
)


class JoyTeleopNode(Node):
    def __init__(self) -> None:
        super().__init__("joy_teleop")
        for name, default in JoyTeleopConfig.defaults().items():
            self.declare_parameter(name, default)
        self.config = JoyTeleopConfig(**{n: self.get_parameter(n).value for n in JoyTeleopConfig.defaults()})
        problems = self.config.problems()
        if problems:
            raise StartupError("invalid parameters: " + "; ".join(problems))
        try:
            mapping = load_mapping(self.config.mapping)
            ranges = bundle_command_ranges(self.config.policy)
        except MappingError as exc:
            raise StartupError(str(exc)) from None
        self.teleop = JoyTeleop(mapping, ranges, self.config.joy_timeout)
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

    def _on_joy(self, msg: Joy) -> None:
        out = self.teleop.update(list(msg.axes), list(msg.buttons), time.monotonic())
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

    def close(self) -> None:
        self._pub.publish(Twist())  # zero on the way out: the robot stops now, not after the policy's timeout


def main(args: list[str] | None = None) -> int:
    return run_node("joy_teleop", JoyTeleopNode, args)


if __name__ == "__main__":
    sys.exit(main())
