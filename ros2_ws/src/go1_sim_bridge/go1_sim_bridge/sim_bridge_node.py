"""sim_bridge_node: the simulated Go1 behind the same topics as the real robot (docs/INTERFACES.md).

Thin ROS wiring around go1_sim_bridge.simulator: the physics runs on its own thread (PhysicsLoop) and publishes
the robot's state after every physics step; ROS callbacks only hand commands and faults to the simulator.

Subscribes /joint_commands (JointCommand), /faults (FaultState, transient local), each from one identified node
(`command_source`, `faults_source`: impaired_loco_ros.sources); another publisher's messages are refused and counted.
Publishes at every physics step /low_state (the controller's input), /odom (ground truth, `publish_odom`), /clock
(when use_sim_time); /joint_states, /imu/data, /foot_contacts at `state_topics_rate`; /diagnostics at 1 Hz.
"""

from __future__ import annotations

import os

# Offscreen rendering needs a GL backend chosen before mujoco is first imported; without a display that is
# OSMesa (CPU). The passive viewer opens its own GLFW window and does not use this.
if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ.setdefault("MUJOCO_GL", "osmesa")

import sys  # noqa: E402
import time  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from impaired_loco_interfaces.msg import FaultState, JointCommand  # noqa: E402
from impaired_loco_ros.node_main import StartupError, run_node  # noqa: E402
from impaired_loco_ros.parameters import declare_settings  # noqa: E402
from impaired_loco_ros.qos import CLOCK_QOS, FAULTS_QOS, RELIABLE_QOS, SENSOR_QOS  # noqa: E402
from impaired_loco_ros.sources import UNLISTED, NamedSource  # noqa: E402
from impaired_loco_ros.state_topics import StateTopics  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock as ClockMsg  # noqa: E402

from impaired_loco import robot_spec as spec  # noqa: E402
from impaired_loco.command import JointTargets  # noqa: E402
from impaired_loco.faults import describe_faults, fault_expiry  # noqa: E402
from impaired_loco.refusals import RefusalLog  # noqa: E402

from go1_sim_bridge.settings import SimBridgeConfig  # noqa: E402
from go1_sim_bridge.simulator import Go1Simulator, PhysicsLoop, RtfMeter, SimState  # noqa: E402
from go1_sim_bridge.video import ROBOT_GEOM_GROUP, VideoRecorder  # noqa: E402


DIAGNOSTICS_PERIOD = 1.0  # s (wall clock: diagnostics keep coming while a lock-step sim waits)
RTF_LOG_PERIOD = 10.0  # s between real-time-factor log lines
RTF_WARN_FRACTION = 0.9  # WARN on /diagnostics when the sim runs below this fraction of the target pace
VIEWER_SYNC_STEPS = 4  # sync the viewer every 4 physics steps (62.5 Hz)
# The executor thread, busy with incoming messages, keeps the GIL up to the switch interval (5 ms by default)
# while the physics thread, due for its 4 ms step, waits: as in the policy node and the hw bridge, 0.2 ms.
GIL_SWITCH_INTERVAL = 0.0002  # s
PENDING_FAULTS_RETRY = 0.05  # s between graph looks for the publisher of a /faults that came before discovery
ODOM_FRAME, BASE_FRAME = "odom", "base_link"



def _stamp(seconds: float) -> Time:
    sec = int(seconds // 1)
    return Time(sec=sec, nanosec=min(int(round((seconds - sec) * 1e9)), 999_999_999))


class SimBridgeNode(Node):
    def __init__(self, **node_kwargs) -> None:
        """`node_kwargs` go to rclpy's Node (context, parameter_overrides: tests run the node in-process)."""
        super().__init__("sim_bridge", **node_kwargs)
        # The one place parameters are declared: names, types and defaults come from SimBridgeConfig. All are
        # read-only, use_sim_time included: a command_timeout another node raises would keep a dead policy's
        # last command on the motors.
        self.config = declare_settings(self, SimBridgeConfig)
        problems = self.config.problems()
        if problems:
            raise StartupError("invalid parameters: " + "; ".join(problems))
        self.sim_time = bool(self.get_parameter("use_sim_time").value)

        self.sim = Go1Simulator(
            self.config.model_variant, self.config.initial_pose, self.config.command_timeout,
            self.config.min_solver_iterations,
        )
        mujoco.set_mju_user_warning(lambda text: self.get_logger().warning(f"MuJoCo: {text.strip()}"))

        self._state_topics = StateTopics(self, self.config.state_topics_rate)
        self._odom_pub = self.create_publisher(Odometry, "/odom", SENSOR_QOS) if self.config.publish_odom else None
        self._clock_pub = self.create_publisher(ClockMsg, "/clock", CLOCK_QOS) if self.sim_time else None
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE_QOS)
        # One source per input: a rogue /joint_commands or /faults publisher is refused, not mixed in.
        self._command_source = NamedSource(self, "/joint_commands", self.config.command_source)
        self._faults_source = NamedSource(self, "/faults", self.config.faults_source)
        self._fault_refusals = RefusalLog("/faults")
        self._pending_faults: bytes | None = None  # came before the graph listed its publisher
        self.create_subscription(JointCommand, "/joint_commands", self._on_command, SENSOR_QOS)
        self._last_faults: bytes | None = None  # the last /faults taken, serialized, to skip repeats
        self.create_subscription(FaultState, "/faults", self._on_faults, FAULTS_QOS, raw=True)
        self._init_messages()

        self._viewer = self._open_viewer() if self.config.viewer else None
        self._video = None
        self._video_error_logged = False
        if self.config.video_path:
            try:
                self._video = VideoRecorder(
                    self.sim.model, self.config.video_path, self.config.video_every_n_steps,
                    self.config.video_width, self.config.video_height,
                )
            except OSError as err:  # a read-only mount, a file in the folder's place
                raise StartupError(f"video_path '{self.config.video_path}': cannot create its folder ({err})") from err
        self.loop = PhysicsLoop(
            self.sim, self._publish_state, lockstep=self.config.lockstep,
            realtime_factor=self.config.realtime_factor, on_event=self._on_event, on_error=self._on_physics_error,
        )
        self._rtf = RtfMeter()
        self._last_rtf: float | None = None
        self._last_rtf_log = time.monotonic()
        self._command_problem: str | None = None
        self._refusals = RefusalLog("/joint_commands")
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics, clock=wall)
        self.create_timer(PENDING_FAULTS_RETRY, self._retry_pending_faults, clock=wall)

        sys.setswitchinterval(GIL_SWITCH_INTERVAL)
        self.loop.start()
        pace = "lock-step (5 physics steps per command)" if self.config.lockstep else (
            f"real time x{self.config.realtime_factor}")
        self.get_logger().info(
            f"Go1 '{self.config.model_variant}' model, {self.config.initial_pose}, "
            f"physics {1 / spec.PHYSICS_DT:.0f} Hz "
            f"in {pace}; {'sim' if self.sim_time else 'wall'}-clock stamps; no command yet: damping "
            f"(kd {spec.DAMPING_KD}) until /joint_commands arrive"
        )

    # --- inputs -------------------------------------------------------------------------------------------
    def _on_command(self, msg: JointCommand, info: dict) -> None:
        refused = self._command_source.admit(info)
        if refused is not None:
            line = self._refusals.note(*refused)
            if line is not None:
                self.get_logger().warning(line)
            return
        self._take_command(msg)

    def _take_command(self, msg: JointCommand) -> None:
        targets = JointTargets.from_arrays(msg.q, msg.dq, msg.kp, msg.kd, msg.tau)
        capped_before = self.sim.capped_commands
        problem = self.loop.submit(targets)
        # Once a second per cause, with the count (a flood of bad commands must not flood the log).
        line = None
        if problem is not None:
            line = self._refusals.note("invalid_commands", f"{problem}; motors in damping until a valid one")
        elif self.sim.capped_commands != capped_before:
            line = self._refusals.note("capped_commands", "gains or targets beyond the safety caps, capped "
                                       f"(kp <= {self.sim.limits.kp_max:g}, kd <= {self.sim.limits.kd_max:g})")
        if line is not None:
            self.get_logger().warning(line)
        if problem is None and self._command_problem is not None:
            # Rate-limited as the refusals are: bad and valid commands alternating would log every recovery.
            line = self._refusals.recovered("invalid_commands", "valid /joint_commands again")
            if line is not None:
                self.get_logger().info(line)
        self._command_problem = problem

    def _on_faults(self, raw: bytes, info: dict) -> None:
        refused = self._faults_source.admit(info)
        if refused is not None:
            # Latest wins: taken at the next graph look if its publisher turns out to be the one followed.
            self._pending_faults = raw if refused[0] == UNLISTED else None
            line = self._fault_refusals.note(*refused)
            if line is not None:
                self.get_logger().warning(line)
            return
        self._pending_faults = None
        self._take_faults(raw)

    def _retry_pending_faults(self) -> None:
        if self._pending_faults is not None and self._faults_source.recheck() is None:
            raw, self._pending_faults = self._pending_faults, None
            self._take_faults(raw)

    def _take_faults(self, raw: bytes) -> None:
        # Taken serialized: /faults repeats at 2 Hz and can be flooded, and the same bytes again change nothing;
        # only a new state is worth deserializing (12 nested Time messages, the bulk of the cost).
        # The CDR bytes after the encapsulation (4) and header.stamp (8): the fault manager's repeats differ only
        # in their stamp.
        content = raw[12:]
        if content == self._last_faults:
            return
        self._last_faults = content
        msg = deserialize_message(raw, FaultState)
        mode, lock = np.array(msg.mode, dtype=np.uint8), np.array(msg.lock_position, dtype=np.float64)
        before = describe_faults(*self.sim.faults)
        # The bridge ends timed faults itself, from onset + duration: a fault stops on time even when the
        # fault manager that set it has died. Onset is on the fault manager's clock, this node's clock too.
        elapsed = self.get_clock().now().nanoseconds * 1e-9 - np.array([t.sec + t.nanosec * 1e-9 for t in msg.onset])
        try:
            expiry = fault_expiry(np.array(msg.duration), np.where(mode != 0, elapsed, 0.0), self.sim.time)
            problem = self.sim.set_faults(mode, lock, expiry)
        except ValueError as err:
            problem = str(err)
        if problem is not None:
            self.get_logger().error(f"refused /faults: {problem}; keeping {before}", throttle_duration_sec=1.0)
            return
        now = describe_faults(*self.sim.faults)
        if now != before:  # /faults also repeats at 2 Hz: log changes only
            # A restarted fault manager starts with none: its clear is taken (it is the authority) and said.
            self.get_logger().info(f"faults in force: {now} (were: {before}; set by /faults)")

    def _on_event(self, message: str) -> None:
        # One call site per severity: rclpy refuses to log from one site at two severities.
        if "following commands" in message or "fault duration over" in message:
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)

    def _on_physics_error(self, err: Exception) -> None:
        if rclpy.ok(context=self.context):  # during shutdown publishing fails by design: not worth a word
            self.get_logger().error(f"physics thread stopped: {type(err).__name__}: {err}")

    # --- outputs ------------------------------------------------------------------------------------------
    def _init_messages(self) -> None:
        # Messages are reused at 250 Hz; publish() serializes them at once.
        self._odom_msg = Odometry()
        self._odom_msg.header.frame_id = ODOM_FRAME
        self._odom_msg.child_frame_id = BASE_FRAME
        self._clock_msg = ClockMsg()

    def _publish_state(self, state: SimState) -> None:
        stamp = _stamp(state.time) if self.sim_time else self.get_clock().now().to_msg()
        try:
            if self._clock_pub is not None:
                self._clock_msg.clock = stamp
                self._clock_pub.publish(self._clock_msg)
            self._state_topics.publish(stamp, stamp.sec + stamp.nanosec * 1e-9, state.q, state.dq, state.tau,
                                       state.quat_wxyz, state.gyro, state.acc, state.foot_force)
            w, x, y, z = state.quat_wxyz
            if self._odom_pub is not None:
                odom = self._odom_msg
                odom.header.stamp = stamp
                pose, twist = odom.pose.pose, odom.twist.twist
                pose.position.x, pose.position.y, pose.position.z = state.base_pos
                pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z = w, x, y, z
                twist.linear.x, twist.linear.y, twist.linear.z = state.base_lin_vel
                twist.angular.x, twist.angular.y, twist.angular.z = state.base_ang_vel
                self._odom_pub.publish(odom)
        except Exception:
            if rclpy.ok(context=self.context):
                raise
            return  # the context went down under us (Ctrl-C): the loop is being stopped
        if self._viewer is not None and state.step % VIEWER_SYNC_STEPS == 0 and self._viewer.is_running():
            with self._viewer.lock():
                self._viewer.sync()
        if self._video is not None:
            self._video.offer(state.step, state.time, self.sim.data.qpos)

    def _open_viewer(self):
        # MuJoCo's viewer exits the process from C when GLFW finds no display: check first, and say so.
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise StartupError("viewer: true needs a display (DISPLAY is not set); use video_path for headless runs")
        import mujoco.viewer

        try:
            viewer = mujoco.viewer.launch_passive(self.sim.model, self.sim.data)
        except Exception as err:
            raise StartupError(f"viewer: true, but the MuJoCo viewer cannot open: {err}") from err
        with viewer.lock():
            viewer.opt.geomgroup[ROBOT_GEOM_GROUP] = 1  # the robot's primitives (the model has no meshes)
        return viewer

    def _publish_diagnostics(self) -> None:
        sim = self.sim
        rtf = self._rtf.sample(sim.time, time.monotonic())
        if rtf is not None:
            self._last_rtf = rtf
        age = sim.command_age()
        mode, lock = sim.faults
        faults = describe_faults(mode, lock)
        status = DiagnosticStatus(name="sim_bridge: physics", hardware_id="go1_sim")
        target = self.config.realtime_factor
        if self.loop.error is not None:
            status.level, status.message = DiagnosticStatus.ERROR, f"physics stopped: {self.loop.error}"
        elif not self.config.lockstep and self._last_rtf is not None and self._last_rtf < RTF_WARN_FRACTION * target:
            status.level, status.message = DiagnosticStatus.WARN, f"slower than real time: rtf {self._last_rtf:.2f}"
        else:
            status.level = DiagnosticStatus.OK
            status.message = ("damping (no fresh command)" if sim.damping else "following commands" if sim.following
                              else f"no fresh command: stop ladder at {sim.ladder.rung.value}")
        values = {
            "rtf": "nan" if self._last_rtf is None else f"{self._last_rtf:.3f}",
            "realtime_factor_target": f"{target}",
            "steps": str(sim.steps),
            "sim_time": f"{sim.time:.3f}",
            "command_age": "inf" if not np.isfinite(age) else f"{age:.3f}",
            "damping": str(sim.damping).lower(),
            "stop_ladder": "following" if sim.following else sim.ladder.rung.value,
            "active_faults": faults,
            "model_variant": self.config.model_variant,
            "lockstep": str(self.config.lockstep).lower(),
            "deadline_resyncs": str(self.loop.clock.resyncs),
            "divergences": str(sim.divergences),
            "capped_commands": str(sim.capped_commands),
            **{f"refused_{k}": str(v) for k, v in self._refusals.totals.items()},
            **{f"refused_faults_{k}": str(v) for k, v in self._fault_refusals.totals.items()},
            "command_publishers": self._command_source.describe(),
            "faults_publishers": self._faults_source.describe(),
        }
        if self._video is not None:
            values["video_frames"] = str(self._video.frames_written)
            values["video_frames_dropped"] = str(self._video.frames_dropped)
            if self._video.error:
                values["video_error"] = self._video.error
                if not self._video_error_logged:  # once: the physics runs on, without a video
                    self._video_error_logged = True
                    self.get_logger().error(f"{self._video.error}; the simulation goes on without a video")
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)
        now = time.monotonic()
        if now - self._last_rtf_log >= RTF_LOG_PERIOD and self._last_rtf is not None:
            self._last_rtf_log = now
            self.get_logger().info(
                f"rtf {self._last_rtf:.3f} (target {target}), {sim.steps} steps, sim time {sim.time:.1f} s, "
                f"{status.message}, faults: {faults}"
            )

    def close(self) -> None:
        """Stop the physics, then the viewer and the video (which writes its file)."""
        self.loop.stop()
        if self._viewer is not None:
            self._viewer.close()
        if self._video is not None:
            self._video.close()
            if self._video.error:
                self.get_logger().error(f"video: {self._video.error} ({self._video.frames_written} frames rendered)")
            else:
                self.get_logger().info(
                    f"video: {self._video.frames_written} frames to {self._video.path} "
                    f"({self._video.frames_dropped} dropped while the renderer was busy)"
                )


def main(args: list[str] | None = None) -> int:
    return run_node("sim_bridge", SimBridgeNode, args)


if __name__ == "__main__":
    sys.exit(main())
