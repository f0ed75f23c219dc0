"""tf_publisher: the robot in RViz and Foxglove. /robot_description (latched), /tf_static (fixed frames: feet,
IMU, trunk), /tf (link frames from /joint_states, odom -> base_link from /odom) at `rate`.

A small robot_state_publisher for the pip world, where the standard one is not available; its maths is
impaired_loco.kinematics (plain numpy, checked against MuJoCo). On a full ROS install run the standard
robot_state_publisher with the same URDF and this node with publish_joint_frames:=false for odom -> base_link.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from geometry_msgs.msg import TransformStamped
from impaired_loco_ros.node_main import StartupError, run_node
from impaired_loco_ros.parameters import declare_settings
from impaired_loco_ros.qos import LATCHED_QOS, SENSOR_QOS, TF_QOS
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from impaired_loco import kinematics
from impaired_loco.urdf import BASE_LINK, URDF_PATH

ODOM_FRAME = "odom"


@dataclass
class TfPublisherConfig:
    """Parameters of tf_publisher; config/tf_publisher.yaml carries the same defaults."""

    robot_description: str = ""  # URDF path; "" = impaired_loco/assets/go1.urdf
    rate: float = 50.0  # Hz of /tf
    publish_joint_frames: bool = True  # false where robot_state_publisher runs
    publish_odom: bool = True  # odom -> base_link from /odom


def _transform(stamp, parent: str, child: str, xyz, quat_wxyz) -> TransformStamped:
    t = TransformStamped()
    t.header.stamp, t.header.frame_id, t.child_frame_id = stamp, parent, child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (float(v) for v in xyz)
    r = t.transform.rotation
    r.w, r.x, r.y, r.z = (float(v) for v in quat_wxyz)
    return t


class TfPublisherNode(Node):
    def __init__(self, **node_kwargs) -> None:
        """`node_kwargs` go to rclpy's Node (context, parameter_overrides: tests run the node in-process)."""
        super().__init__("tf_publisher", **node_kwargs)
        self.config = declare_settings(self, TfPublisherConfig)
        if not self.config.rate > 0.0:
            raise StartupError(f"invalid parameters: rate must be > 0, got {self.config.rate}")
        path = Path(self.config.robot_description or URDF_PATH)
        try:
            self.urdf = path.read_text()
            self.tree = kinematics.JointTree.from_urdf(self.urdf)
        except (OSError, ValueError) as exc:
            raise StartupError(f"robot_description {path}: {exc}") from None
        self._joints: JointState | None = None
        self._odom: Odometry | None = None
        self._tf_pub = self.create_publisher(TFMessage, "/tf", TF_QOS)
        if self.config.publish_joint_frames:
            self.create_publisher(String, "/robot_description", LATCHED_QOS).publish(String(data=self.urdf))
            stamp = self.get_clock().now().to_msg()
            static = [_transform(stamp, *f) for f in kinematics.frames(self.tree, {}, moving=False)]
            self._static_pub = self.create_publisher(TFMessage, "/tf_static", LATCHED_QOS)
            self._static_pub.publish(TFMessage(transforms=static))
            self.create_subscription(JointState, "/joint_states", self._on_joints, SENSOR_QOS)
        if self.config.publish_odom:
            self.create_subscription(Odometry, "/odom", self._on_odom, SENSOR_QOS)
        self.create_timer(1.0 / self.config.rate, self._publish)
        self.get_logger().info(
            f"{path.name}: {len(self.tree.links)} links; /tf at {self.config.rate:g} Hz"
            + (" with the link frames" if self.config.publish_joint_frames else "")
            + (f" and {ODOM_FRAME} -> {BASE_LINK}" if self.config.publish_odom else "")
        )

    def _on_joints(self, msg: JointState) -> None:
        self._joints = msg

    def _on_odom(self, msg: Odometry) -> None:
        self._odom = msg

    def _publish(self) -> None:
        transforms = []
        joints, odom = self._joints, self._odom
        if joints is not None and len(joints.name) == len(joints.position):
            positions = dict(zip(joints.name, joints.position))
            transforms += [_transform(joints.header.stamp, *f)
                           for f in kinematics.frames(self.tree, positions, moving=True)]
        if odom is not None:
            p, o = odom.pose.pose.position, odom.pose.pose.orientation
            transforms.append(_transform(odom.header.stamp, ODOM_FRAME, BASE_LINK, (p.x, p.y, p.z),
                                         (o.w, o.x, o.y, o.z)))
        if transforms:
            self._tf_pub.publish(TFMessage(transforms=transforms))


def main(args: list[str] | None = None) -> int:
    return run_node("tf_publisher", TfPublisherNode, args)


if __name__ == "__main__":
    sys.exit(main())
