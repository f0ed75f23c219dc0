"""The robot-state topics every bridge publishes, from one place, so the policy node cannot tell the bridges apart.

/low_state (impaired_loco_interfaces/LowState) goes out at every state the bridge gets: it is what the controller
subscribes to, one message per tick. /joint_states, /imu/data and /foot_contacts carry the same state for tools
(the recorder, rviz, the fault manager's lock angle) at `tools_rate` Hz: each message a node takes costs its
executor about 0.2 ms of Python holding the GIL, three of them per tick at 250-500 Hz was most of a core.
"""

from __future__ import annotations

import math

import numpy as np
from impaired_loco_interfaces.msg import FootContacts, LowState
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from impaired_loco import robot_spec as spec
from impaired_loco_ros.qos import SENSOR_QOS

IMU_FRAME = "imu"
ZERO3 = np.zeros(3)
ZERO4 = np.zeros(4)
NO_CONTACT = [False] * spec.NUM_LEGS


class RateDivider:
    """Picks the ticks that keep a stream at `rate` Hz out of a faster one, on the ticks' own time stamps.

    A tick is due when it starts a new 1/rate slot of its stamp; rate 0 passes every tick. On stamps that
    step at exactly 1/k of the slot this keeps every k-th tick, and it never bunches after a gap.
    """

    def __init__(self, rate: float) -> None:
        self.rate = rate
        self._slot: int | None = None

    def due(self, t: float) -> bool:
        if self.rate <= 0.0:
            return True
        # A microsecond of slack: stamps built from a float sim time land a hair below the slot edge.
        slot = math.floor(t * self.rate + 1e-6)
        if slot == self._slot:
            return False
        self._slot = slot
        return True


def fill_low_state(
    low: LowState,
    stamp,
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
    quat_wxyz: np.ndarray | None,
    gyro: np.ndarray | None,
    acc: np.ndarray | None,
    foot_force: np.ndarray | None,
) -> list[bool]:
    """Write one state into `low` (the message every bridge sends the controller); returns the foot contacts."""
    low.header.stamp = stamp
    low.position, low.velocity, low.effort = q, dq, tau
    low.imu_valid = quat_wxyz is not None
    if quat_wxyz is not None:
        w, x, y, z = quat_wxyz
        low.orientation = np.array([x, y, z, w], dtype=np.float64)
        low.angular_velocity, low.linear_acceleration = gyro, acc
    else:
        low.orientation, low.angular_velocity, low.linear_acceleration = ZERO4, ZERO3, ZERO3
    low.feet_valid = foot_force is not None
    contact = NO_CONTACT
    if foot_force is not None:
        contact = (np.asarray(foot_force) > spec.FOOT_CONTACT_FORCE).tolist()
        low.foot_force, low.foot_contact = foot_force, contact
    else:
        low.foot_force, low.foot_contact = ZERO4, NO_CONTACT
    return contact


class StateTopics:
    """Publishers of /low_state (every state) and the standard topics (at `tools_rate`), on `node`.

    Call `publish` from one thread only: the messages are reused, and publish() serializes them at once.
    """

    def __init__(self, node: Node, tools_rate: float) -> None:
        self._low_pub = node.create_publisher(LowState, "/low_state", SENSOR_QOS)
        self._joint_pub = node.create_publisher(JointState, "/joint_states", SENSOR_QOS)
        self._imu_pub = node.create_publisher(Imu, "/imu/data", SENSOR_QOS)
        self._feet_pub = node.create_publisher(FootContacts, "/foot_contacts", SENSOR_QOS)
        self._tools = RateDivider(tools_rate)
        self._low = LowState()
        self._joint = JointState()
        self._joint.name = list(spec.JOINT_NAMES)
        self._imu = Imu()
        self._imu.header.frame_id = IMU_FRAME
        self._feet = FootContacts()

    def publish(
        self,
        stamp,
        seconds: float,
        q: np.ndarray,
        dq: np.ndarray,
        tau: np.ndarray,
        quat_wxyz: np.ndarray | None,
        gyro: np.ndarray | None,
        acc: np.ndarray | None,
        foot_force: np.ndarray | None,
    ) -> None:
        """One state: `stamp` (builtin_interfaces/Time) for the headers, `seconds` the same time as a float.
        None for the IMU or the feet when the bridge has no such reading (the topic is then not published)."""
        low = self._low
        contact = fill_low_state(low, stamp, q, dq, tau, quat_wxyz, gyro, acc, foot_force)
        self._low_pub.publish(low)
        if self._tools.due(seconds):
            self._publish_tools(stamp, q, dq, tau, quat_wxyz, gyro, acc, foot_force, contact)

    def _publish_tools(self, stamp, q, dq, tau, quat_wxyz, gyro, acc, foot_force, contact) -> None:
        j = self._joint
        j.header.stamp = stamp
        j.position, j.velocity, j.effort = q.tolist(), dq.tolist(), tau.tolist()
        self._joint_pub.publish(j)
        if quat_wxyz is not None:
            imu = self._imu
            imu.header.stamp = stamp
            o, av, la = imu.orientation, imu.angular_velocity, imu.linear_acceleration
            o.w, o.x, o.y, o.z = (float(v) for v in quat_wxyz)
            av.x, av.y, av.z = (float(v) for v in gyro)
            la.x, la.y, la.z = (float(v) for v in acc)
            self._imu_pub.publish(imu)
        if foot_force is not None:
            feet = self._feet
            feet.header.stamp = stamp
            feet.force, feet.contact = foot_force, contact
            self._feet_pub.publish(feet)
