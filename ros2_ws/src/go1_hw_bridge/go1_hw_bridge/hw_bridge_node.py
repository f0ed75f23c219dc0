"""hw_bridge_node: the real Go1 (or MIT motors) behind the same topics as the sim bridge (docs/INTERFACES.md).

Thin ROS wiring: the 500 Hz loop (go1_hw_bridge.loop) runs on its own thread and publishes the robot state after
each send; ROS callbacks only hand commands, faults and requests to the supervisor.

Subscribes /joint_commands (JointCommand, sensor QoS), /faults (FaultState, transient local; only from the node
`inputs.faults_source`, the fault manager: impaired_loco_ros.sources).
Publishes /low_state (the controller's input), /joint_states, /imu/data, /foot_contacts (each state received,
through impaired_loco_ros.state_topics, as the sim bridge), /diagnostics (1 Hz); udp transport also /joy
(sensor_msgs/Joy, the Go1 handheld remote at the policy rate; layout in go1_hw_bridge.remote).
Services (std_srvs/Trigger): /estop, /estop_reset; ~/stand_up, ~/lie_down, ~/damp, ~/enable_commands,
~/handover (follow the one other publisher of /joint_commands);
transport can only: ~/enter_motor_mode, ~/exit_motor_mode, ~/set_zero (in damping only).
/estop_reset is refused unless `inputs.estop_reset_authority` names `service` (simulation, tests): on the robot an
e-stop is released from the operator's own device, the remote's `inputs.reset_chord` held `inputs.reset_hold` s
(read from LowState, not the network) or the console on the robot's computer (go1_hw_bridge.console). The
remote's `inputs.estop_chord` (L2+B) latches the e-stop from here, whatever happens to /joy on the network.
The bridge runs on the robot's clock: `use_sim_time` true is refused at start-up, and every parameter at run time.
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from impaired_loco_interfaces.msg import FaultState, JointCommand
from impaired_loco_ros.node_main import run_node
from impaired_loco_ros.qos import FAULTS_QOS, RELIABLE_QOS, SERVICE_QOS
from impaired_loco_ros.state_topics import StateTopics
from impaired_loco_ros.sources import UNLISTED, NamedSource
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Joy
from std_srvs.srv import Trigger

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets
from impaired_loco.plausibility import StateGate
from impaired_loco.refusals import RefusalLog

from go1_hw_bridge import console, remote, settings
from go1_hw_bridge.errors import BridgeError, ConfigError
from go1_hw_bridge.loop import LoopConfig, LowLevelLoop, Transport, set_cpu_affinity, set_realtime_priority
from go1_hw_bridge.safety import SafetyLayer
from go1_hw_bridge.signals import RobotState
from go1_hw_bridge.supervisor import AMBIGUOUS, REQUESTS, Mode, Supervisor
from go1_hw_bridge.transport_can import SPECIAL_REQUESTS, MitCanTransport, bus_load
from go1_hw_bridge.transport_udp import SdkUdpTransport

DIAGNOSTICS_PERIOD = 1.0  # s
COMMAND_TOPIC = "/joint_commands"
# s: the executor takes /joint_commands at most this often (the loop's period: a newer command than that is never
# sent anyway). A flood once took the executor thread a whole core (~0.3 ms a message to take, check and submit on
# a loaded core, 4.5 kHz): it kept the loop from the GIL, and at SCHED_FIFO it ran the bridge's core into the
# kernel's real-time throttling (950 ms of each second), which stops every thread of the core for 50 ms.
COMMAND_TAKE_GAP = spec.LOWLEVEL_DT
# Sensor data QoS with a queue of one: while the executor waits out COMMAND_TAKE_GAP, DDS keeps the newest only.
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
GRAPH_CHECK_PERIOD = 0.005  # s between checks of who publishes /joint_commands (DDS discovery takes far longer)
ERROR_LOG_PERIOD = 5.0  # s between repeated loop-error log lines
JITTER_TARGET = 0.0005  # s, period jitter p99 above which /diagnostics warns
BUS_LOAD_WARN = 0.8  # fraction of a CAN bus's bandwidth
JOY_PERIOD = 0.95 * spec.CONTROL_DT  # s: /joy at the policy rate (the 5 % absorbs the arrival jitter of states)
GIL_SWITCH_INTERVAL = 0.0001  # s
LOOP_STOP_TIMEOUT = 5.0  # s for the loop thread to send its shutdown damping and end (~20 ms when not loaded)
# Counters that grow in normal operation (an express cycle often runs before the robot's reply is in).
NORMAL_COUNTERS = frozenset({"cycles_without_state", "cycles", "express_cycles"})
UNITLESS_TIMING = frozenset({"rate_hz", "overruns", "skipped_cycles", "cpu_fraction"})  # the rest are seconds


def publisher_id(info: dict) -> bytes:
    """The DDS GID of a message's publisher, from rclpy's message info (empty when the middleware gives none)."""
    gid = info.get("publisher_gid") if isinstance(info, dict) else None
    data = gid.get("data") if isinstance(gid, dict) else gid
    return bytes(data) if data is not None else b""


def motor_report(state: RobotState | None) -> dict[str, str]:
    """Motor temperatures and error modes for /diagnostics, in normal running too."""
    if state is None:
        return {"motor_temperatures_c": "unknown", "motor_temperature_max_c": "nan", "motor_errors": "unknown"}
    out = {"motor_errors": "none"}
    if state.motor_error is not None and np.any(state.motor_error != 0):
        out["motor_errors"] = ", ".join(f"{spec.JOINT_SHORT_NAMES[i]} {int(e):#04x}"
                                        for i, e in enumerate(state.motor_error) if e)
    t = state.temperature
    if t is None or not np.any(np.isfinite(t)):
        out.update(motor_temperatures_c="unknown", motor_temperature_max_c="nan")
    else:
        out["motor_temperatures_c"] = " ".join(f"{spec.JOINT_SHORT_NAMES[i]}={v:.0f}" for i, v in enumerate(t))
        out["motor_temperature_max_c"] = f"{np.nanmax(t):.0f}"
    return out


def make_transport(config: settings.HwBridgeConfig) -> Transport:
    if config.transport == "udp":
        return SdkUdpTransport(config.udp)
    return MitCanTransport(config.can)


class HwBridgeNode(Node):
    def __init__(self, **node_kwargs) -> None:
        """`node_kwargs` go to rclpy's Node (context, parameter_overrides: tests run the node in-process)."""
        super().__init__("hw_bridge", **node_kwargs)
        # rclpy's own clock switch: on sim time nothing advances the clock here, every command's stamp lies in the
        # future and the walking robot drops to damping. Refused now, and at run time with every other parameter.
        if self.get_parameter("use_sim_time").value:
            raise ConfigError("use_sim_time is true: the hardware bridge runs on the robot's clock only (drop "
                              "use_sim_time for this node; the simulation's bridge is sim_bridge_node)")
        # The one place parameters are declared: names, types and defaults come from go1_hw_bridge.settings.
        read_only = ParameterDescriptor(read_only=True)
        for name, default in settings.defaults().items():
            self.declare_parameter(name, default, read_only)
        self.add_on_set_parameters_callback(self._refuse_parameter_change)  # after the declarations it would refuse
        self.config = settings.from_parameters({n: self.get_parameter(n).value for n in settings.defaults()})
        inputs = self.config.inputs
        self._input_counters: Counter[str] = Counter()
        self._console = None
        if "console" in inputs.estop_reset_authority:
            path = inputs.console_socket or console.default_socket_path(self.context.get_domain_id(),
                                                                       self.get_fully_qualified_name())
            self._console = console.ConsoleServer(path, self._console_request, self._console_refused,
                                                  private_dir=not inputs.console_socket)
        try:
            self.transport = make_transport(self.config)
        except BridgeError:
            if self._console is not None:
                self._console.close()
            raise
        self.supervisor = Supervisor(self.config.supervisor,
                                     SafetyLayer(self.config.safety, wire=getattr(self.transport, "wire_image", None)),
                                     cycle_period=1.0 / self.config.loop.rate_hz)
        self._refusals = RefusalLog(COMMAND_TOPIC)
        self._command_publisher_count = -1
        self._graph_checked = -math.inf
        self._last_command_seq: int | None = None  # publication sequence number of the last /joint_commands
        self._command_publishers: list[tuple[bytes, str]] = []  # (GID, node) of each /joint_commands publisher
        self.supervisor.release_hint = self._release_hint()
        # By node name: a fault manager restarted after SIGKILL publishes beside its dead endpoint, which stays on
        # the graph ~20 s (measured 19.1 s here before: its clear refused as "several publishers" all that time).
        self._faults_source = NamedSource(self, "/faults", inputs.faults_source)
        self._fault_refusals = RefusalLog("/faults")
        self._pending_faults: FaultState | None = None  # came before the graph listed its publisher
        self._remote_refusals = RefusalLog("the remote's frame (LowState.wirelessRemote)")
        self._reset_chord = remote.ChordHold(frozenset(inputs.reset_chord), inputs.reset_hold)
        self._estop_chord = remote.ChordPress(frozenset(inputs.estop_chord))

        self._state_topics = StateTopics(self, self.config.loop.state_topics_rate)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE_QOS)
        # The remote rides in LowState: reliable like the `joy` package's /joy, decimated to the policy rate.
        self._joy_pub = (self.create_publisher(Joy, "/joy", RELIABLE_QOS)
                         if isinstance(self.transport, SdkUdpTransport) else None)
        self._last_joy = -math.inf
        self.create_subscription(JointCommand, COMMAND_TOPIC, self._on_command, COMMAND_QOS)
        self._last_take = -math.inf  # when the executor last took a command
        self._command_counts: Counter[str] = Counter()
        self.create_subscription(FaultState, "/faults", self._on_faults, FAULTS_QOS)
        # SERVICE_QOS's deep request queue: with rclpy's default 10, 40 of 50 simultaneous /estop calls (an operator's
        # among them) were never answered.
        self.create_service(Trigger, "/estop", self._service("estop"), qos_profile=SERVICE_QOS)
        self.create_service(Trigger, "/estop_reset", self._service("estop_reset"), qos_profile=SERVICE_QOS)
        for name in REQUESTS:
            if not name.startswith("estop"):
                self.create_service(Trigger, f"~/{name}", self._service(name), qos_profile=SERVICE_QOS)
        if isinstance(self.transport, MitCanTransport):
            for name in SPECIAL_REQUESTS:
                self.create_service(Trigger, f"~/{name}", self._motor_service(name), qos_profile=SERVICE_QOS)
            self._warn_bus_load(self.config.loop)

        self._last_counts: Counter[str] = Counter()
        self._last_error_log = -math.inf
        self._realtime = "off"
        self._cpu = "any"
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics, clock=wall)
        self.loop = LowLevelLoop(self.transport, self.supervisor, self._publish_state, self.config.loop,
                                 on_error=self._on_loop_error, gate=StateGate(self.config.plausibility))
        self.loop.start()
        if self._console is not None:
            self._console.start()
        priority = self.config.loop.realtime_priority
        if priority:
            # Pinned to one core, the loop must preempt the executor thread's callbacks (set_realtime_priority).
            pinned = self.config.loop.cpu >= 0
            problem = set_realtime_priority(priority, self.loop.native_id if pinned else None)
            if problem is None:
                self._realtime = f"SCHED_FIFO {priority}" + (", loop +1" if pinned else "")
                self.get_logger().info(f"all threads run SCHED_FIFO priority {priority}"
                                       + (", the 500 Hz loop one above" if pinned else ""))
            else:
                self._realtime = f"off ({problem})"
                self.get_logger().warning(f"cannot set SCHED_FIFO priority {priority} ({problem}): normal scheduling")
        cpu = self.config.loop.cpu
        if cpu >= 0:
            problem = set_cpu_affinity(cpu)
            if problem is None:
                self._cpu = str(cpu)
                self.get_logger().info(f"all threads pinned to CPU {cpu}")
            else:
                self._cpu = f"any ({problem})"
                self.get_logger().warning(f"cannot pin to CPU {cpu} ({problem}): running on any CPU")
        where = (f"{self.config.udp.robot_ip}:{self.config.udp.robot_port} from port {self.config.udp.local_port}"
                 if self.config.transport == "udp" else f"{self.config.can.interface} {list(self.config.can.channels)}")
        self.get_logger().info(
            f"{self.config.transport} transport to {where}, loop {self.config.loop.rate_hz:g} Hz; in DAMPING. "
            f"~/stand_up, then ~/enable_commands to follow /joint_commands; /estop latches damping; to release "
            f"it: {self.supervisor.release_hint}; /faults from {inputs.faults_source} only"
        )

    def _release_hint(self) -> str:
        inputs, ways = self.config.inputs, []
        if "remote" in inputs.estop_reset_authority:
            ways.append(f"hold {'+'.join(inputs.reset_chord)} alone on the Go1 remote for {inputs.reset_hold:g} s")
        if "console" in inputs.estop_reset_authority:
            ways.append(f"run go1_estop_release on the robot's computer (socket {self._console.path})")
        if "service" in inputs.estop_reset_authority:
            ways.append("call /estop_reset")
        return " or ".join(ways)

    def _refuse_parameter_change(self, params) -> SetParametersResult:
        # The bridge's own parameters are read-only already; this refuses rclpy's built-in use_sim_time too.
        names = ", ".join(p.name for p in params)
        return SetParametersResult(successful=False, reason=(
            f"hw_bridge parameters are read at start-up only (refused: {names}): restart the bridge to change them"))

    def _warn_bus_load(self, loop: LoopConfig) -> None:
        rate = loop.rate_hz + (1.0 / spec.CONTROL_DT if loop.send_on_command else 0.0)  # + the policy's express cycles
        for channel, load in zip(self.config.can.channels, bus_load(self.config.can, rate)):
            if load > BUS_LOAD_WARN:
                self.get_logger().warning(
                    f"CAN bus {channel} would be {load:.0%} loaded at {rate:g} Hz: fewer motors per bus, a lower "
                    "loop.rate_hz or a faster bus"
                )

    # --- inputs (executor thread) -------------------------------------------------------------------------
    def _on_command(self, msg: JointCommand, info: dict) -> None:
        early = self._last_take + COMMAND_TAKE_GAP - time.monotonic()
        if early > 0.0:
            # A flood: the executor waits (without the GIL) instead of taking each message; DDS keeps the newest.
            self._command_counts["commands_throttled"] += 1
            time.sleep(early)
        received = self._last_take = time.monotonic()
        targets = JointTargets.from_arrays(msg.q, msg.dq, msg.kp, msg.kd, msg.tau)
        stamp_age = (self.get_clock().now().nanoseconds - (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)) * 1e-9
        source = self._command_source(info)
        refused = self.supervisor.submit_command(targets, received, source=source, stamp_age=stamp_age)
        if refused is None:
            if self.supervisor.mode is Mode.COMMAND:
                self.loop.express()  # sent now, on this thread: only a command that will be sent is worth it
            return
        line = self._refusals.note(*refused)
        if line is not None:
            self.get_logger().warning(line)

    def _command_source(self, info: dict) -> bytes:
        """The sender's GID: from the message info where rclpy gives it, else from the graph (Jazzy: the topic's
        only publisher; AMBIGUOUS while several publish, since their messages cannot be told apart)."""
        gid = publisher_id(info)
        if gid:
            return gid
        now = time.monotonic()
        # A writer numbers its messages 1, 2, 3, ...: a number that does not increase is another writer's. A new
        # publisher's data can arrive before the graph lists it, so this sees a rogue joining at its first message.
        seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
        interleaved = seq is not None and self._last_command_seq is not None and seq <= self._last_command_seq
        if seq is not None:
            self._last_command_seq = seq
        if interleaved:
            self._graph_checked = now
            self._refresh_publishers()
            return AMBIGUOUS
        if now - self._graph_checked >= GRAPH_CHECK_PERIOD:  # ~25 us a query: not for every message of a flood
            self._graph_checked = now
            if self.count_publishers(COMMAND_TOPIC) != self._command_publisher_count:
                self._refresh_publishers()
        return self._command_publishers[0][0] if len(self._command_publishers) == 1 else AMBIGUOUS

    def _refresh_publishers(self) -> None:
        infos = self.get_publishers_info_by_topic(COMMAND_TOPIC)
        self._command_publishers = [(bytes(i.endpoint_gid), f"{i.node_namespace.rstrip('/')}/{i.node_name}") for i in infos]
        self._command_publisher_count = len(infos)

    def _on_faults(self, msg: FaultState, info: dict) -> None:
        refused = self._faults_source.admit(info)
        if refused is not None:
            self._refuse_faults(msg, refused)
            return
        self._pending_faults = None
        self._apply_faults(msg)

    def _refuse_faults(self, msg: FaultState, refused: tuple[str, str]) -> None:
        cause, message = refused
        self._input_counters[f"faults_{cause}"] += 1
        # Latest wins: taken at the next graph check if its publisher turns out to be the fault manager.
        self._pending_faults = msg if cause == UNLISTED else None
        line = self._fault_refusals.note(cause, message)
        if line is not None:
            self.get_logger().warning(line)

    def _retry_pending_faults(self) -> None:
        if self._pending_faults is not None and self._faults_source.recheck() is None:
            msg, self._pending_faults = self._pending_faults, None
            self._apply_faults(msg)

    def _apply_faults(self, msg: FaultState) -> None:
        now_ros = self.get_clock().now().nanoseconds * 1e-9
        onset = np.array([t.sec + t.nanosec * 1e-9 for t in msg.onset])
        elapsed = np.where(np.asarray(msg.mode) != 0, now_ros - onset, 0.0)
        self.supervisor.set_faults(
            np.array(msg.mode), np.array(msg.lock_position), np.array(msg.duration), elapsed, time.monotonic()
        )

    def _service(self, name: str):
        def handle(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            if name == "estop_reset" and "service" not in self.config.inputs.estop_reset_authority:
                self._input_counters["refused_estop_resets"] += 1
                response.success = False
                response.message = ("the network cannot release an e-stop on this robot: "
                                    f"{self.supervisor.release_hint} (inputs.estop_reset_authority)")
            else:
                response.success, response.message = self.supervisor.request(name, time.monotonic())
            self._log_request(name, response)
            return response

        return handle

    def _console_request(self, line: str) -> tuple[bool, str]:
        """A request from the local console (its own thread)."""
        if line != console.RELEASE:
            return False, f"unknown console request '{line[:40]}'; the console only takes {console.RELEASE}"
        return self._release("the console")

    def _console_refused(self, message: str) -> None:
        self._input_counters["refused_console_requests"] += 1
        self.get_logger().warning(message)

    def _release(self, by: str) -> tuple[bool, str]:
        was = self.supervisor.estopped
        ok, message = self.supervisor.request("estop_reset", time.monotonic())
        if was:
            self.get_logger().info(f"e-stop released from {by}: {message}")
        return ok, message

    def _motor_service(self, name: str):
        def handle(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            if self.supervisor.mode is not Mode.DAMPING:
                response.success, response.message = False, f"{name} only in damping (now {self.supervisor.mode.value})"
            else:
                response.success, response.message = self.transport.request_special(name)
            self._log_request(name, response)
            return response

        return handle

    def _log_request(self, name: str, response: Trigger.Response) -> None:
        # One call site per severity: rclpy refuses a call site that changes severity between calls.
        if response.success:
            self.get_logger().info(f"{name}: {response.message}")
        else:
            self.get_logger().warning(f"{name} refused: {response.message}")

    # --- outputs (loop thread) ------------------------------------------------------------------------------
    def _publish_state(self, state: RobotState) -> None:
        try:
            self._publish(state)
        except Exception:
            if self.context.ok():
                raise
            # Ctrl-C shut the context down under the running loop; close() is about to stop it.

    def _publish(self, state: RobotState) -> None:
        now = self.get_clock().now()
        stamp = now.to_msg()
        self._state_topics.publish(stamp, now.nanoseconds * 1e-9, state.q, state.dq, state.tau_est,
                                   state.quaternion, state.gyro, state.acc, state.foot_force)
        if self._joy_pub is not None and state.stamp - self._last_joy >= JOY_PERIOD:
            self._last_joy = state.stamp
            self._publish_joy(stamp)

    def _publish_joy(self, stamp) -> None:
        reading, problem = remote.read(self.transport.wireless_remote())
        if problem is not None:
            # Published released (sticks centred, no button): the teleop's command goes to zero, no chord fires.
            self._input_counters["remote_refused_frames"] += 1
            line = self._remote_refusals.note("implausible", problem)
            if line is not None:
                self.get_logger().warning(line)
        plausible = None if problem else reading
        if self._estop_chord.update(plausible):
            self.supervisor.request("estop", time.monotonic())
            self.get_logger().warning(f"E-STOP from the remote ({'+'.join(self.config.inputs.estop_chord)})")
        if self._reset_chord.update(plausible, time.monotonic()) and (
                "remote" in self.config.inputs.estop_reset_authority):
            self._release(f"the remote ({'+'.join(self.config.inputs.reset_chord)} held)")
        axes, buttons = remote.to_joy(reading)
        msg = Joy(axes=axes, buttons=buttons)
        msg.header.stamp = stamp
        msg.header.frame_id = "go1_remote"
        self._joy_pub.publish(msg)

    def _on_loop_error(self, text: str) -> None:
        now = time.monotonic()
        if now - self._last_error_log >= ERROR_LOG_PERIOD:
            self._last_error_log = now
            self.get_logger().error(f"low-level loop error (answered with damping; repeats are counted):\n{text}")

    # --- diagnostics (executor thread) ----------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        self._refresh_publishers()  # a publisher swapped for another between two commands keeps the count
        self._retry_pending_faults()
        for event in self.supervisor.drain_events():
            self.get_logger().info(event)
        now = time.monotonic()
        sup = self.supervisor.status(now)
        timing = self.loop.stats()
        counts: Counter[str] = Counter(sup["counters"])
        counts.update(self.transport.counters)
        counts.update(self.loop.counters)
        counts.update({f"safety_{k}": v for k, v in self.supervisor.safety.counters.items()})
        counts.update(self._input_counters)
        counts.update(self._command_counts)
        grew = sorted(k for k in counts if counts[k] > self._last_counts[k] and k not in NORMAL_COUNTERS)
        self._last_counts = counts

        level, problems = DiagnosticStatus.OK, []
        if sup["estop"]:
            problems.append("E-STOP latched")
        if not sup["state_ok"]:
            problems.append(f"no robot state ({sup['state_age']:.2f} s)")
        if not self.loop.alive:
            problems.append("low-level loop stopped")
        if "internal_errors" in grew:
            problems.append(f"loop errors: {self.loop.last_error}")
        motors = motor_report(self.loop.last_state)
        if problems:
            level = DiagnosticStatus.ERROR
        else:
            if len(self._command_publishers) > 1:
                problems.append(f"{len(self._command_publishers)} publishers on {COMMAND_TOPIC}: none is followed while "
                                "their messages cannot be told apart")
            hottest = float(motors["motor_temperature_max_c"])
            if hottest >= self.loop.gate.config.temperature_warn:
                problems.append(f"motor temperature {hottest:.0f} C")
            if grew:
                problems.append("new: " + ", ".join(f"{k} +{counts[k]}" for k in grew))
            if timing["period_jitter_p99"] > JITTER_TARGET:
                problems.append(f"period jitter p99 {timing['period_jitter_p99'] * 1e3:.2f} ms")
            level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
        message = f"{sup['mode']}; " + ("; ".join(problems) + "; " if problems else "") + f"last: {sup['last_event']}"

        values = {
            "transport": self.config.transport,
            "mode": sup["mode"],
            "estop": str(sup["estop"]).lower(),
            "state_age_s": f"{sup['state_age']:.4f}",
            "command_age_s": f"{sup['command_age']:.4f}",
            "commands_received": str(sup["commands_received"]),
            "active_faults": sup["faults"],
            "last_event": sup["last_event"],
            "power_protect_count": str(sup["power_count"]),
            "realtime": self._realtime,
            "cpu": self._cpu,
            "command_source": sup["command_source"],
            "command_publishers": ", ".join(f"{name} ({gid.hex()[:16]})" for gid, name in self._command_publishers) or "none",
            "last_state_refusal": self.loop.last_refusal or "none",
            "faults_source": self.config.inputs.faults_source,
            "faults_publishers": self._faults_source.describe(),
            "estop_release": self.supervisor.release_hint,
            **motors,
        }
        for k, v in timing.items():
            if k in UNITLESS_TIMING:
                values[k] = f"{v:.3f}"
            else:
                values[f"{k}_ms"] = f"{v * 1e3:.3f}"
        values.update({k: str(v) for k, v in sorted(counts.items())})
        if isinstance(self.transport, MitCanTransport):
            values["motor_mode"] = str(self.transport.motor_mode).lower()
            values["last_bus_error"] = self.transport.last_error
        status = DiagnosticStatus(level=level, name="hw_bridge", message=message, hardware_id="go1")
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)

    def close(self) -> None:
        """Stop the loop (it sends damping as it goes), then the transport, once the loop thread has ended: closed
        under a loop still sending its damping, the bus or socket would fail it (a loaded machine can hold the
        thread past a short join)."""
        if self._console is not None:
            self._console.close()
        self.loop.stop(LOOP_STOP_TIMEOUT)
        if self.loop.alive:
            self.get_logger().error(
                f"the low-level loop did not stop within {LOOP_STOP_TIMEOUT:g} s: transport left open")
            return
        self.transport.close()


def main(args: list[str] | None = None) -> int:
    # A thread holding the GIL keeps it up to the switch interval (5 ms by default) while the loop thread waits
    # to run its cycle: after each callback the executor thread rebuilds its wait set in Python for a few hundred
    # microseconds. 0.1 ms bounds that wait to a twentieth of a period.
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)
    return run_node("hw_bridge", HwBridgeNode, args, errors=(BridgeError,))


if __name__ == "__main__":
    sys.exit(main())
