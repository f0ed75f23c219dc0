"""fault_manager: serves /inject_fault and publishes the faults in force on /faults (docs/INTERFACES.md).

The decisions are impaired_loco.faults.FaultTable's (validation; a rejected request changes nothing); this node
moves requests in and FaultState out: on every change, and every `publish_period` so that a late subscriber
that missed the transient-local sample still converges. Timed faults are cleared when their duration is up.
Times (onset) are this node's clock: sim time when use_sim_time, as the rest of a simulated trial.

The bridges end timed faults themselves from onset + duration, so a fault stops on time when this node has died.
A (re)started fault manager starts with no faults in force and publishes that: the bridges take the clear and log
it. It does not try to recover an earlier manager's faults: the latched /faults sample dies with its publisher,
and a table kept on disk could re-inject a stale fault into a new trial (docs/runtime_sim.md).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, fields

import numpy as np
from builtin_interfaces.msg import Time
from impaired_loco_interfaces.msg import FaultState
from impaired_loco_interfaces.srv import InjectFault
from impaired_loco_ros.node_main import StartupError, run_node
from impaired_loco_ros.parameters import declare_settings
from impaired_loco_ros.qos import FAULTS_QOS, SENSOR_QOS, SERVICE_QOS
from rclpy.node import Node
from sensor_msgs.msg import JointState

from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultSnapshot, FaultTable

EXPIRY_CHECK_PERIOD = 0.02  # s: a timed fault ends within 20 ms of its duration


@dataclass
class FaultManagerConfig:
    """Every parameter of fault_manager, with its default; config/fault_manager.yaml carries the same values."""

    publish_period: float = 0.5  # s between periodic /faults messages (2 Hz), besides one on every change
    joint_state_max_age: float = 0.5  # s: an older /joint_states is no basis for "lock where it is" (NaN)

    def problems(self) -> list[str]:
        """What is wrong with these values; empty when they are valid."""
        return [
            f"{f.name} must be a positive number of seconds, got {getattr(self, f.name)}"
            for f in fields(self)
            if not (math.isfinite(getattr(self, f.name)) and getattr(self, f.name) > 0.0)
        ]



def _time_msg(seconds: float) -> Time:
    sec = int(seconds // 1)
    return Time(sec=sec, nanosec=min(int(round((seconds - sec) * 1e9)), 999_999_999))


def fault_state_msg(snapshot: FaultSnapshot, stamp: Time) -> FaultState:
    """FaultState for a snapshot; onset zero where the joint is NORMAL, as the message documents."""
    msg = FaultState()
    msg.header.stamp = stamp
    msg.mode = snapshot.mode.astype(np.uint8)
    msg.lock_position = snapshot.lock_position.astype(np.float64)
    msg.onset = [_time_msg(t) if m else Time() for t, m in zip(snapshot.onset, snapshot.mode)]
    msg.duration = snapshot.duration.astype(np.float64)
    return msg


class FaultManagerNode(Node):
    def __init__(self, **node_kwargs) -> None:
        """`node_kwargs` go to rclpy's Node (context, parameter_overrides: tests run the node in-process)."""
        super().__init__("fault_manager", **node_kwargs)
        # The one place parameters are declared: names, types and defaults come from FaultManagerConfig; all
        # read-only, use_sim_time included (fault onsets are on this node's clock).
        self.config = declare_settings(self, FaultManagerConfig)
        problems = self.config.problems()
        if problems:
            raise StartupError("invalid parameters: " + "; ".join(problems))

        self.table = FaultTable()
        self._q_meas: np.ndarray | None = None
        self._q_meas_time = -math.inf
        self._order: dict[tuple[str, ...], np.ndarray | None] = {}
        self._pub = self.create_publisher(FaultState, "/faults", FAULTS_QOS)
        self.create_subscription(JointState, "/joint_states", self._on_joint_state, SENSOR_QOS)
        self.create_service(InjectFault, "/inject_fault", self._on_inject, qos_profile=SERVICE_QOS)
        self.create_timer(self.config.publish_period, self._publish)
        self.create_timer(EXPIRY_CHECK_PERIOD, self._expire)
        self._publish()
        self.get_logger().info(
            "serving /inject_fault; no faults in force (a fault an earlier fault_manager set is cleared on the "
            "bridges: they log it)"
        )

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_joint_state(self, msg: JointState) -> None:
        names = tuple(msg.name)
        if names not in self._order:
            index = {n: i for i, n in enumerate(names)}
            self._order[names] = (
                np.array([index[n] for n in spec.JOINT_NAMES]) if all(n in index for n in spec.JOINT_NAMES) else None
            )
        order = self._order[names]
        if order is None or len(msg.position) != len(names):
            return  # not the Go1's joints: no basis for a lock angle
        self._q_meas = np.asarray(msg.position, dtype=np.float64)[order]
        self._q_meas_time = self._now()

    def _on_inject(self, request: InjectFault.Request, response: InjectFault.Response) -> InjectFault.Response:
        now = self._now()
        fresh = now - self._q_meas_time <= self.config.joint_state_max_age
        ok, message = self.table.apply(
            request.joint, request.mode, request.lock_position, request.duration, now,
            self._q_meas if fresh else None,
        )
        response.success, response.message = ok, message
        if ok:
            self.get_logger().info(f"inject_fault: {message}; in force: {self.table.describe()}")
            self._publish()
        else:
            self.get_logger().warning(
                f"inject_fault rejected (joint '{request.joint}', mode '{request.mode}', lock_position "
                f"{request.lock_position}, duration {request.duration}): {message}"
            )
        response.active_faults = fault_state_msg(self.table.snapshot(), self.get_clock().now().to_msg())
        return response

    def _expire(self) -> None:
        ended = self.table.expire(self._now())
        if ended:
            self.get_logger().info(
                f"fault duration over: cleared {', '.join(ended)}; in force: {self.table.describe()}"
            )
            self._publish()

    def _publish(self) -> None:
        self._pub.publish(fault_state_msg(self.table.snapshot(), self.get_clock().now().to_msg()))


def main(args: list[str] | None = None) -> int:
    return run_node("fault_manager", FaultManagerNode, args)


if __name__ == "__main__":
    sys.exit(main())
