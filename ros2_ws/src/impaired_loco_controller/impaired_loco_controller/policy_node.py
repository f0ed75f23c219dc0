"""policy_node: runs the student estimator and the policy at 50 Hz on the robot's state (docs/runtime_controller.md).

Thin ROS wiring around controller.Controller. The robot's state comes in one message per bridge tick
(/low_state), and its callback only stores the latest message with its receipt time: checking and converting
happen once per control step, on the control thread. /cmd_vel is not on the executor at all: a node of its
own, with a keep-last-1 subscription, is spun for one message by the control thread after each step, so a
flood costs this process the DDS reception (C, no GIL) and one take per step, whatever its rate. The control
loop runs on its own thread on absolute deadlines (loop_timing.DeadlineLoop), not on an rclpy timer, whose
period drifts with the executor's load.
It never subscribes to /faults: the joint status comes from the estimator.
"""

from __future__ import annotations

import csv
import gc
import math
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist
from impaired_loco_interfaces.msg import JointCommand, JointStatusEstimate, LowState
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from impaired_loco import robot_spec as spec
from impaired_loco.diagnosis import DiagnosisConfig, DiagnosisFilter
from impaired_loco.policy_bundle import BundleError, PolicyBundle
from impaired_loco.rolling_stats import RollingStats
from impaired_loco.threads import for_each_thread
from impaired_loco_controller.controller import (
    REQUESTS,
    CommandStatus,
    Controller,
    ControllerConfig,
    Mode,
    Sensors,
    StepResult,
    low_state_sensors,
    warm_up,
)
from impaired_loco_controller.loop_timing import DeadlineLoop, PhaseAligner, RateMeter
from impaired_loco_ros.node_main import StartupError, run_node
from impaired_loco_ros.parameters import declare_settings
from impaired_loco_ros.polled_topic import PolledTopic
from impaired_loco_ros.qos import RELIABLE_QOS, SENSOR_QOS, SERVICE_QOS

STATS_WINDOW = 500  # control steps (10 s) behind each percentile in /diagnostics
WARN_THROTTLE_S = 1.0
TIMING_COLUMNS = ("woke", "mode", "period", "lateness", "missed", "state_age", "inference", "latency", "held")
# A thread holding the GIL keeps it up to the switch interval (5 ms by default) while the control thread, due
# now, waits: with the executor busy on incoming messages that was most of the step's latency and jitter.
GIL_SWITCH_INTERVAL = 0.0002  # s
# /cmd_vel as the contract has it (reliable, volatile) but keeping only the newest sample: compatible with every
# reliable publisher, and a flood leaves one message waiting, not a queue.
CMD_VEL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)



class PolicyNode(Node):
    def __init__(self, **node_kwargs) -> None:
        """`node_kwargs` go to rclpy's Node (context, parameter_overrides: tests run the node in-process)."""
        super().__init__("policy_node", **node_kwargs)
        # The one place parameters are declared: names, defaults and types come from ControllerConfig. All are
        # read-only, use_sim_time included: a timeout or a clock another node could change at run time would
        # undo the safety ladder (a cmd_vel_timeout of 1e6 s keeps a dead teleop's command in force).
        self.config = declare_settings(self, ControllerConfig)
        problems = self.config.problems()
        if problems:
            raise StartupError("invalid parameters: " + "; ".join(problems))

        try:
            # No torch import here: with onnxruntime (the default) the node runs where torch is not installed.
            self.bundle = PolicyBundle.load(self.config.policy, backend=self.config.inference_backend,
                                            threads=self.config.torch_threads)
        except BundleError as exc:
            raise StartupError(str(exc)) from None
        warm_up(self.bundle, self.bundle.history_length)
        self.controller = Controller(self.bundle, self.config)
        self.get_logger().info(
            f"loaded bundle '{self.bundle.name}' from {self.bundle.path} "
            f"(estimator: {'yes' if self.bundle.has_estimator else 'no'}, "
            f"command ranges vx {self.bundle.command_ranges[0].tolist()} vy {self.bundle.command_ranges[1].tolist()} "
            f"yaw {self.bundle.command_ranges[2].tolist()}); state passive"
            + (", autostart on" if self.config.autostart else "")
        )

        # Threads: the executor (callbacks, services, diagnostics) and the control loop. `_lock` guards the
        # controller; the subscription callbacks only replace `_latest_state` / `_latest_cmd` (an atomic
        # assignment), so a message never waits for a policy step. `_inputs_lock` guards turning them into
        # `_sensors` and the command filter's input (the loop and the services both do).
        self._lock = threading.Lock()
        self._inputs_lock = threading.Lock()
        self._sensors = Sensors()
        self._latest_state: tuple[LowState, float] | None = None
        self._taken_state: tuple[LowState, float] | None = None
        self._latest_cmd: tuple[Twist, float] | None = None
        self._taken_cmd: tuple[Twist, float] | None = None
        self._stats_lock = threading.Lock()
        self._inference = RollingStats(STATS_WINDOW)
        self._latency = RollingStats(STATS_WINDOW)
        self._jitter = RollingStats(STATS_WINDOW)
        self._rate = RateMeter(time.perf_counter())
        self._loop = DeadlineLoop(spec.CONTROL_DT)
        self._timing_rows: list[tuple] = []

        self._cmd_pub = self.create_publisher(JointCommand, "/joint_commands", SENSOR_QOS)
        self._status_pub = None
        if self.bundle.has_estimator:
            self._status_pub = self.create_publisher(JointStatusEstimate, "/joint_status", RELIABLE_QOS)
            # The published diagnosis goes through the same filter the evaluation scores (impaired_loco.diagnosis).
            self._diagnosis = DiagnosisFilter(spec.NUM_JOINTS + 1, 1,
                                              DiagnosisConfig.from_metadata(self.bundle.metadata))
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE_QOS)
        self.create_subscription(LowState, "/low_state", self._on_low_state, SENSOR_QOS)
        self._cmd_vel = PolledTopic(self, "cmd_vel", Twist, "/cmd_vel", self._on_cmd_vel, CMD_VEL_QOS)
        for name in REQUESTS:
            self.create_service(Trigger, f"~/{name}", self._service(name), qos_profile=SERVICE_QOS)
        self.create_timer(self.config.diagnostics_period, self._publish_diagnostics)

        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._control_loop, name="policy_control", daemon=True)

    # --- inputs -----------------------------------------------------------------------------------------
    def _on_low_state(self, msg: LowState) -> None:
        self._latest_state = (msg, time.perf_counter())

    def _on_cmd_vel(self, msg: Twist) -> None:
        self._latest_cmd = (msg, time.perf_counter())

    def _take_inputs(self) -> Sensors:
        """The sensors with the latest /low_state and the command filter with the latest /cmd_vel folded in."""
        with self._inputs_lock:
            latest = self._latest_state
            if latest is not None and latest is not self._taken_state:
                self._taken_state = latest
                msg, stamp = latest
                self._sensors = low_state_sensors(
                    self._sensors, stamp, msg.position, msg.velocity, msg.imu_valid, msg.orientation,
                    msg.angular_velocity, msg.feet_valid, msg.foot_force,
                )
                invalid = self._sensors.invalid
                if invalid is not None and invalid[1] == stamp:
                    self.get_logger().warning(f"implausible /low_state: {invalid[0]}",
                                              throttle_duration_sec=WARN_THROTTLE_S)
            command = self._latest_cmd
            if command is not None and command is not self._taken_cmd:
                self._taken_cmd = command
                self._update_command(*command)
            return self._sensors

    def _update_command(self, msg: Twist, stamp: float) -> None:
        value = (msg.linear.x, msg.linear.y, msg.angular.z)
        with self._lock:
            status = self.controller.commands.update(np.array(value), stamp)
        if status is CommandStatus.REJECTED:
            self.get_logger().warning(f"rejected /cmd_vel {value}: not finite; using zero command",
                                   throttle_duration_sec=WARN_THROTTLE_S)
        elif status is CommandStatus.CLAMPED:
            self.get_logger().warning(f"/cmd_vel {value} clamped to the bundle's command ranges "
                                   f"{self.bundle.command_ranges.tolist()}", throttle_duration_sec=WARN_THROTTLE_S)

    def _service(self, name: str):
        def handle(_request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            sensors = self._take_inputs()
            with self._lock:
                response.success, response.message = self.controller.request(name, sensors, time.perf_counter())
            if response.success:
                self.get_logger().info(f"~/{name}: {response.message}")
            else:
                self.get_logger().warning(f"~/{name}: {response.message}")
            return response

        return handle

    # --- control loop -----------------------------------------------------------------------------------
    def start(self) -> None:
        self._set_realtime_priority()
        sys.setswitchinterval(GIL_SWITCH_INTERVAL)
        # Everything built so far (torch, the bundle, rclpy) lives until exit: out of the collector's sight,
        # a full collection no longer walks it in the middle of a control step.
        gc.collect()
        gc.freeze()
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        self._write_timing_log()
        self._cmd_vel.close()

    def _set_realtime_priority(self) -> None:
        """SCHED_FIFO for every thread of the process, not only the control thread: a control thread that
        outranks the executor thread would still wait for the GIL whenever the executor holds it and is
        preempted by a normal process (priority inversion). Threads created later inherit the policy."""
        priority = self.config.realtime_priority
        if priority == 0:
            return
        problem = for_each_thread(lambda tid: os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority)))
        if problem is None:
            self.get_logger().info(f"all threads run SCHED_FIFO priority {priority}")
        else:
            self.get_logger().warning(
                f"cannot set SCHED_FIFO priority {priority} ({problem}); normal scheduling "
                "(needs CAP_SYS_NICE or an rtprio limit, e.g. in /etc/security/limits.conf)"
            )

    def _control_loop(self) -> None:
        loop = self._loop
        aligner = PhaseAligner() if self.config.align_to_state else None
        previous_woke: float | None = None
        loop.start()
        while not self._stop.is_set():
            tick = loop.wait()
            sensors = self._take_inputs()
            with self._lock:
                result = self.controller.step(sensors, tick.woke)
            try:
                self._cmd_pub.publish(self._command_msg(result))
                published = time.perf_counter()
                if self._status_pub is not None and result.status_prob is not None:
                    self._status_pub.publish(self._status_msg(result))
                # The next /cmd_vel, if one came: taken here, after the command is out, at most one per step.
                self._cmd_vel.poll()
            except Exception:
                # rclpy's SIGINT/SIGTERM handler shuts the context down before spin() returns; publishing
                # then fails. That is the normal way out, not an error worth a traceback.
                if not self.context.ok():
                    return
                raise
            for event in result.events:
                # One call site per severity: rclpy's logger refuses a severity change at the same line.
                if event.unsafe:
                    self.get_logger().error(event.text)
                elif event.warning:
                    self.get_logger().warning(event.text)
                else:
                    self.get_logger().info(event.text)

            period = tick.woke - previous_woke if previous_woke is not None else math.nan
            previous_woke = tick.woke
            state_age = tick.woke - result.state_stamp if result.state_stamp is not None else math.nan
            # A held command answers no new state: it has no state -> command latency.
            fresh = result.state_stamp is not None and not result.held
            latency = published - result.state_stamp if fresh else math.nan
            self._record(tick.woke, result, period, tick.woke - tick.deadline, tick.missed, state_age, latency)
            if aligner is not None:
                # The age of the state at the start of the step is what the grid's phase controls.
                loop.shift(aligner.correction(state_age))

    def _record(self, woke: float, result: StepResult, period: float, lateness: float, missed: int,
                state_age: float, latency: float) -> None:
        with self._stats_lock:
            self._rate.tick()
            if math.isfinite(period):
                self._jitter.add(abs(period - spec.CONTROL_DT))
            if result.inference_time is not None:
                self._inference.add(result.inference_time)
                self._latency.add(latency)
            if self.config.timing_log:
                inference = result.inference_time if result.inference_time is not None else math.nan
                row = (woke, result.mode.value, period, lateness, missed, state_age, inference, latency,
                       int(result.held))
                self._timing_rows.append(row)

    def _command_msg(self, result: StepResult) -> JointCommand:
        msg = JointCommand()
        msg.header.stamp = self.get_clock().now().to_msg()
        c = result.command
        msg.q, msg.dq, msg.kp, msg.kd, msg.tau = c.q, c.dq, c.kp, c.kd, c.tau
        return msg

    def _status_msg(self, result: StepResult) -> JointStatusEstimate:
        msg = JointStatusEstimate()
        msg.header.stamp = self.get_clock().now().to_msg()
        prob = result.status_prob.astype(np.float32)
        status = int(self._diagnosis.update(prob)[0])
        msg.probability = prob
        msg.status = status
        msg.impaired_joint = spec.JOINT_SHORT_NAMES[status - 1] if status > 0 else ""
        msg.confidence = float(self._diagnosis.average[0, status])
        msg.latent = result.latent.astype(np.float32).tolist()
        return msg

    # --- diagnostics ------------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        now = time.perf_counter()
        with self._stats_lock:
            rate = self._rate.read(now)
            values = {
                "loop_rate_hz": rate,
                "inference_p50_ms": self._inference.percentile(50) * 1e3,
                "inference_p99_ms": self._inference.percentile(99) * 1e3,
                "latency_p99_ms": self._latency.percentile(99) * 1e3,
                "jitter_p99_ms": self._jitter.percentile(99) * 1e3,
                "missed_deadlines": self._loop.missed_total,
            }
        with self._lock:
            mode = self.controller.mode
            reason = self.controller.last_unsafe_reason
            hold, holds = self.controller.hold_reason, self.controller.holds
            # What the policy sees: the filtered command after the slew limits, zero outside walk.
            command = self.controller.slew.output.copy() if mode is Mode.WALK else np.zeros(3)
        joints = self._sensors.joints
        state_age = (now - joints.stamp) * 1e3 if joints is not None else math.nan
        values.update(state=mode.value, state_age_ms=state_age, command=np.round(command, 3).tolist(),
                      holds=holds, policy=self.bundle.name)
        status = DiagnosticStatus(name="policy_node: control loop", hardware_id=self.bundle.name)
        if reason:
            status.level, status.message = DiagnosticStatus.ERROR, f"damping: {reason}"
        elif hold:
            status.level, status.message = DiagnosticStatus.WARN, f"{mode.value}: holding the last command ({hold})"
        elif joints is None:
            status.level, status.message = DiagnosticStatus.WARN, "waiting for /low_state"
        elif mode is not Mode.PASSIVE and math.isfinite(rate) and rate < 0.98 / spec.CONTROL_DT:
            status.level, status.message = DiagnosticStatus.WARN, f"control loop at {rate:.1f} Hz"
        else:
            status.level, status.message = DiagnosticStatus.OK, mode.value
        status.values = [
            KeyValue(key=k, value=f"{v:.3f}" if isinstance(v, float) else str(v)) for k, v in values.items()
        ]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def _write_timing_log(self) -> None:
        if not self.config.timing_log:
            return
        path = Path(self.config.timing_log)
        path.parent.mkdir(parents=True, exist_ok=True)
        with self._stats_lock, path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(TIMING_COLUMNS)
            writer.writerows(self._timing_rows)
        self.get_logger().info(f"wrote {len(self._timing_rows)} step timings to {path}")


def _started() -> PolicyNode:
    node = PolicyNode()
    node.start()
    return node


def main(args: list[str] | None = None) -> int:
    return run_node("policy_node", _started, args)


if __name__ == "__main__":
    sys.exit(main())
