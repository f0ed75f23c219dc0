"""Core of the policy node, free of ROS: state machine, stand-up ramp, velocity command filter and slew limits,
staleness.

The node (policy_node.py) only moves messages in and out; every decision the robot's safety depends on is
made here and unit-tested without a ROS graph. Times are seconds on one monotonic clock chosen by the caller
(the node uses time.perf_counter), so tests can drive the controller with hand-picked times.

States:
  passive  -> no torque at all (kp = kd = tau = 0): the state the robot powers up in.
  stand_up -> ramp from the measured pose to robot_spec.DEFAULT_JOINT_POS over `stand_duration` s with the
              stand gains, then hold the default pose.
  walk     -> the policy: ObservationPipeline.observe -> bundle.act -> record_action, q = action_to_target; the
              command it sees follows /cmd_vel (clamped, zero when stale) at the slew rates (SlewLimiter).
  damping  -> kp = 0, kd = DAMPING_KD, tau = 0: the robot sinks slowly. Entered on request, on a real fault
              (trunk tilt past FALL_TILT, an implausible state, a non-finite action) or when the input the
              current state needs has been missing for `state_damp_timeout`; left only by an explicit request.

A ladder, not a cliff (docs/runtime_controller.md argues the thresholds): in stand_up and walk, input older than
`state_timeout` makes the controller hold its last command (the bridge's PD keeps the targets; the stand-up ramp
pauses) and say so; it resumes where it was once the input is fresh, and damps only when the gap passes
`state_damp_timeout` after the node itself has held for `state_damp_timeout - state_timeout`.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from impaired_loco import attitude
from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets
from impaired_loco.observation import OBS_DIM, ObservationPipeline, action_to_target
from impaired_loco.policy_bundle import BACKENDS


class Mode(str, enum.Enum):
    PASSIVE = "passive"
    STAND_UP = "stand_up"
    WALK = "walk"
    DAMPING = "damping"


MAX_STATE_DAMP_TIMEOUT = 0.5  # s; the longest hold on stale input the runtime allows (docs/runtime_controller.md)
SLEW_RATES = (1.0, 1.0, 2.0)  # vx m/s^2, vy m/s^2, yaw rad/s^2: ControllerConfig's defaults (see there)

# Service name (~/<name>) -> the state it requests.
REQUESTS: dict[str, Mode] = {"passive": Mode.PASSIVE, "stand": Mode.STAND_UP, "walk": Mode.WALK, "damp": Mode.DAMPING}


@dataclass
class ControllerConfig:
    """Every parameter of the policy node, with its default; config/policy_node.yaml carries the same values.

    All are read at start-up only: the node declares them read-only and refuses a change at run time.
    """

    policy: str = "go1_fault_aware"  # bundle name under policies/ or a directory path; read at start-up only
    # onnxruntime: the bundle's actor.onnx (exported and parity-checked with actor.pt at export), no torch; in the
    # running node it halves the inference time of torchscript (benchmarks/runtime.json). torchscript runs actor.pt.
    inference_backend: str = "onnxruntime"
    autostart: bool = False  # stand up once the state has settled, then walk once the ramp is done
    autostart_settle: float = 1.0  # s of continuously fresh state before autostart stands up
    cmd_vel_timeout: float = 0.5  # s without /cmd_vel -> zero command (reached at the slew rates below)
    # Slew-rate limits of the command the policy sees (benchmarks/command_slew.json): a full-stick reversal in one
    # step made the simulated robot fall in 3-4 of 6 runs; at these rates none of the range's corner reversals did.
    slew_rate_vx: float = SLEW_RATES[0]  # m/s^2
    slew_rate_vy: float = SLEW_RATES[1]  # m/s^2
    slew_rate_yaw: float = SLEW_RATES[2]  # rad/s^2
    state_timeout: float = 0.05  # s without joint state (and, in walk, IMU / foot contacts) -> hold last command
    state_damp_timeout: float = 0.25  # s without that input -> damping (the hold's end)
    stand_duration: float = 2.0  # s, stand-up ramp from the measured pose to the default pose
    align_to_state: bool = True  # nudge the 50 Hz grid to run just after a joint state arrives (less latency)
    torch_threads: int = 1  # batch-1 inference is fastest on one thread and leaves the other cores alone
    realtime_priority: int = 0  # SCHED_FIFO priority of all the node's threads; 0 = normal scheduling
    diagnostics_period: float = 1.0  # s between /diagnostics messages
    timing_log: str = ""  # CSV of every step's timing, written at exit ("" = off; benchmarks set it)

    def problems(self) -> list[str]:
        """What is wrong with these values, empty when they are valid."""
        out = []
        if not self.policy.strip():
            out.append("policy must name a bundle under policies/ or a directory")
        for name in ("cmd_vel_timeout", "state_timeout", "state_damp_timeout", "stand_duration", "diagnostics_period",
                     "autostart_settle"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                out.append(f"{name} must be a positive number of seconds, got {value}")
        for name in ("slew_rate_vx", "slew_rate_vy", "slew_rate_yaw"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                out.append(f"{name} must be a positive, finite rate (per second), got {value}")
        if self.state_timeout > 0.1:
            # The runtime promises to stop computing new targets within 100 ms of the last joint state.
            out.append(f"state_timeout must be <= 0.1 s, got {self.state_timeout}")
        if not self.state_timeout < self.state_damp_timeout <= MAX_STATE_DAMP_TIMEOUT:
            # A hold longer than half a second lets a trotting robot tip over on the legs it stood on.
            out.append(f"state_damp_timeout must be > state_timeout ({self.state_timeout}) and "
                       f"<= {MAX_STATE_DAMP_TIMEOUT} s, got {self.state_damp_timeout}")
        if self.inference_backend not in BACKENDS:
            out.append(f"inference_backend must be one of {', '.join(BACKENDS)}, got '{self.inference_backend}'")
        if self.torch_threads < 1:
            out.append(f"torch_threads must be >= 1, got {self.torch_threads}")
        if not 0 <= self.realtime_priority <= 99:
            out.append(f"realtime_priority must be 0 (off) .. 99, got {self.realtime_priority}")
        return out


class Actor(Protocol):
    """What the controller needs of a policy bundle (impaired_loco.policy_bundle.PolicyBundle)."""

    kp: np.ndarray
    kd: np.ndarray
    command_ranges: np.ndarray
    has_estimator: bool

    def act(self, obs: np.ndarray, history: np.ndarray): ...


def warm_up(actor: Actor, history_length: int, calls: int = 5) -> None:
    """Run the actor a few times on zeros: TorchScript optimises a module on its first calls (tens of ms
    each), which must happen before the 50 Hz loop, not in its first walk step."""
    obs, history = np.zeros(OBS_DIM, dtype=np.float32), np.zeros((history_length, OBS_DIM), dtype=np.float32)
    for _ in range(calls):
        actor.act(obs, history)


@dataclass(frozen=True)
class StandUpRamp:
    """Joint targets that move from `start` to the default pose over `duration` s, then stay there.

    The profile is a half cosine: zero target velocity at both ends, so the ramp neither jerks off the
    ground nor overshoots at the top, and every joint moves monotonically from its start to its goal.
    """

    start: np.ndarray
    duration: float
    goal: np.ndarray = field(default_factory=lambda: spec.DEFAULT_JOINT_POS.copy())

    def progress(self, elapsed: float) -> float:
        """0 at the start, 1 from `duration` on."""
        s = min(max(elapsed / self.duration, 0.0), 1.0)
        return 0.5 * (1.0 - math.cos(math.pi * s))

    def target(self, elapsed: float) -> np.ndarray:
        return self.start + self.progress(elapsed) * (self.goal - self.start)

    def done(self, elapsed: float) -> bool:
        return elapsed >= self.duration


class CommandStatus(enum.Enum):
    ACCEPTED = "accepted"
    CLAMPED = "clamped"
    REJECTED = "rejected"


class VelocityCommandFilter:
    """The velocity command the policy sees: clamped to the bundle's ranges, zero when bad or stale."""

    def __init__(self, ranges: np.ndarray, timeout: float) -> None:
        self.ranges = np.asarray(ranges, dtype=np.float64).reshape(3, 2)
        self.timeout = timeout
        self._command = np.zeros(3)
        self._stamp: float | None = None

    def update(self, command: np.ndarray, now: float) -> CommandStatus:
        """Take (vx, vy, yaw rate) received at `now`.

        A non-finite component rejects the whole message and sets the command to zero: holding the previous
        command would keep the robot going on input that is known to be broken.
        """
        value = np.asarray(command, dtype=np.float64).reshape(3)
        self._stamp = now
        if not np.all(np.isfinite(value)):
            self._command = np.zeros(3)
            return CommandStatus.REJECTED
        self._command = np.clip(value, self.ranges[:, 0], self.ranges[:, 1])
        return CommandStatus.CLAMPED if np.any(self._command != value) else CommandStatus.ACCEPTED

    def is_stale(self, now: float) -> bool:
        return self._stamp is None or now - self._stamp > self.timeout

    def current(self, now: float) -> np.ndarray:
        """The command to use at `now`: zero when none arrived within the timeout."""
        return np.zeros(3) if self.is_stale(now) else self._command.copy()


class SlewLimiter:
    """The command the policy sees: it follows the filtered command at most `rates` (vx, vy, yaw) per second.

    The policy was trained on commands that change between episodes, not within a step: a full-stick reversal
    handed over at once asks it for a gait change it never learnt, and the simulated robot fell. A stale or bad
    command's zero is reached the same way, so a stop is a deceleration, not a jolt.
    """

    def __init__(self, rates: np.ndarray) -> None:
        self.rates = np.asarray(rates, dtype=np.float64).reshape(3)
        self.output = np.zeros(3)
        self._time: float | None = None

    def reset(self) -> None:
        """Back to zero (a new walk starts standing still)."""
        self.output = np.zeros(3)
        self._time = None

    def step(self, target: np.ndarray, now: float) -> np.ndarray:
        """The output at `now`, moved towards `target` by at most rates x the time since the previous step."""
        dt = 0.0 if self._time is None else max(now - self._time, 0.0)
        self._time = now
        limit = self.rates * dt
        self.output = self.output + np.clip(np.asarray(target, dtype=np.float64) - self.output, -limit, limit)
        return self.output.copy()


@dataclass(frozen=True)
class Reading:
    """One sensor value with the time it was received (the caller's monotonic clock)."""

    value: tuple[np.ndarray, ...]
    stamp: float

    def age(self, now: float) -> float:
        return now - self.stamp


@dataclass(frozen=True)
class Sensors:
    """The latest reading of each input; None until the first one arrives.

    joints: (q, dq); imu: (quat_wxyz, gyro); feet: (foot_force,). `invalid`: why the latest state message was
    refused and when it arrived; it is in force until a valid joint state arrives after it.
    """

    joints: Reading | None = None
    imu: Reading | None = None
    feet: Reading | None = None
    invalid: tuple[str, float] | None = None

    def implausible(self) -> str | None:
        """Why the newest state message is unusable, or None when the newest one was valid."""
        if self.invalid is None:
            return None
        reason, stamp = self.invalid
        return reason if self.joints is None or stamp > self.joints.stamp else None


def imu_reading(
    quat_xyzw: tuple[float, float, float, float], gyro: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """(quat_wxyz normalised, gyro) from a ROS Imu's orientation (x, y, z, w) and angular velocity.

    Raises:
        ValueError: when a value is not finite or the quaternion is degenerate.
    """
    x, y, z, w = quat_xyzw
    quat = np.array([w, x, y, z], dtype=np.float64)
    gyro_arr = np.asarray(gyro, dtype=np.float64)
    norm = float(np.linalg.norm(quat))
    if not (np.all(np.isfinite(quat)) and np.all(np.isfinite(gyro_arr))):
        raise ValueError("IMU message has a non-finite orientation or angular velocity")
    if norm < 0.5:
        raise ValueError(f"IMU orientation is not a unit quaternion (norm {norm:.3f})")
    return quat / norm, gyro_arr


def low_state_sensors(
    previous: Sensors,
    stamp: float,
    position: np.ndarray,
    velocity: np.ndarray,
    imu_valid: bool,
    orientation_xyzw: np.ndarray,
    gyro: np.ndarray,
    feet_valid: bool,
    foot_force: np.ndarray,
) -> Sensors:
    """The sensors after one LowState (robot order, received at `stamp`): every reading it carries replaced.

    An implausible message (wrong sizes, a non-finite value, a degenerate quaternion, a negative or non-finite
    force) changes no reading and is recorded in `invalid`, so the controller damps rather than use it. A
    reading the bridge does not have (imu_valid / feet_valid false) keeps its previous value, which then ages.
    """
    q, dq = np.asarray(position, dtype=np.float64), np.asarray(velocity, dtype=np.float64)
    try:
        if q.shape != (spec.NUM_JOINTS,) or dq.shape != (spec.NUM_JOINTS,):
            raise ValueError(f"low state has {q.shape} positions and {dq.shape} velocities, not {spec.NUM_JOINTS}")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise ValueError("joint state has a non-finite position or velocity")
        imu = previous.imu
        if imu_valid:
            x, y, z, w = (float(v) for v in orientation_xyzw)
            imu = Reading(imu_reading((x, y, z, w), tuple(float(v) for v in gyro)), stamp)
        feet = previous.feet
        if feet_valid:
            force = np.asarray(foot_force, dtype=np.float64)
            if force.shape != (spec.NUM_LEGS,) or not np.all(np.isfinite(force)):
                raise ValueError(f"foot force {force.tolist()} is not {spec.NUM_LEGS} finite values")
            feet = Reading((force,), stamp)
    except ValueError as exc:
        return dataclasses.replace(previous, invalid=(str(exc), stamp))
    return Sensors(joints=Reading((q, dq), stamp), imu=imu, feet=feet, invalid=previous.invalid)


@dataclass(frozen=True)
class Event:
    """A state change and why; `unsafe` when the controller forced damping (long gap, fall, bad state or output),
    `warning` for a rung below that (holding the last command on stale input)."""

    text: str
    unsafe: bool
    warning: bool = False


@dataclass(frozen=True)
class StepResult:
    """What one control step produced."""

    command: JointTargets
    mode: Mode
    state_stamp: float | None  # receipt time of the joint state the step used
    inference_time: float | None = None  # s spent in estimator + policy (walk only)
    action: np.ndarray | None = None
    status_prob: np.ndarray | None = None
    latent: np.ndarray | None = None
    events: tuple[Event, ...] = ()  # state changes since the previous step, one log line each
    held: bool = False  # the command is the last one repeated: the input is stale (the ladder's first rung)


class Controller:
    """The policy node's decisions, one `step()` per 50 Hz tick; `request()` for operator transitions."""

    def __init__(self, actor: Actor, config: ControllerConfig, clock=None) -> None:
        self.actor = actor
        self.config = config
        self.pipeline = ObservationPipeline(num_envs=1)
        self.commands = VelocityCommandFilter(actor.command_ranges, config.cmd_vel_timeout)
        self.slew = SlewLimiter(np.array([config.slew_rate_vx, config.slew_rate_vy, config.slew_rate_yaw]))
        self.mode = Mode.PASSIVE
        self._autostart_pending = config.autostart
        self._fresh_since: float | None = None  # since when every input has been fresh, for autostart
        self._ramp: StandUpRamp | None = None
        self._mode_since = 0.0
        self._pending_events: list[Event] = []
        self.last_unsafe_reason = ""  # why the controller last forced damping, for diagnostics
        self._last_q = spec.DEFAULT_JOINT_POS.copy()  # what passive/damping commands carry before any state
        self._hold_since: float | None = None  # since when the command is held on stale input
        self._held_command: JointTargets | None = None  # what a hold repeats in walk: the last walk command
        self.holds = 0  # holds since start-up, for diagnostics
        self.hold_reason = ""  # why the command is held now; "" when it is not

    def standing(self, now: float) -> bool:
        """True once the stand-up ramp has reached the default pose."""
        return self.mode is Mode.STAND_UP and self._ramp is not None and self._ramp.done(now - self._mode_since)

    def _enter(self, mode: Mode, now: float, sensors: Sensors, why: str, unsafe: bool = False) -> None:
        previous = self.mode
        self.mode = mode
        self._mode_since = now
        if mode is Mode.STAND_UP:
            # A fresh joint state is guaranteed by the callers; ramp from where the joints really are.
            q = sensors.joints.value[0]
            start = np.clip(q, spec.SAFE_POSITION_LOWER, spec.SAFE_POSITION_UPPER)
            self._ramp = StandUpRamp(start=start, duration=self.config.stand_duration)
        elif mode is Mode.WALK:
            # A new walk starts from a fresh history, zero last actions, the gait clock at 0 and standing still.
            self.pipeline.reset()
            self.slew.reset()
            # Until the first walk step, a hold keeps the pose the ramp reached.
            self._held_command = JointTargets.hold(spec.DEFAULT_JOINT_POS, spec.STAND_KP, spec.STAND_KD)
        self._hold_since, self.hold_reason = None, ""
        self._pending_events.append(Event(f"{previous.value} -> {mode.value}: {why}", unsafe))
        self.last_unsafe_reason = why if unsafe else ""

    def _fresh(self, reading: Reading | None, now: float) -> bool:
        return reading is not None and reading.age(now) <= self.config.state_timeout

    def _stale_inputs(self, sensors: Sensors, now: float, mode: Mode) -> list[str]:
        """The inputs `mode` needs that are missing or older than state_timeout, described for a log line."""
        needed = [("joint state", sensors.joints)]
        if mode is Mode.WALK:
            needed += [("IMU", sensors.imu), ("foot contacts", sensors.feet)]
        out = []
        for name, reading in needed:
            if reading is None:
                out.append(f"no {name} yet")
            elif not self._fresh(reading, now):
                out.append(f"{name} {reading.age(now) * 1e3:.0f} ms old")
        return out

    def request(self, name: str, sensors: Sensors, now: float) -> tuple[bool, str]:
        """An operator's transition request (~/passive, ~/stand, ~/walk, ~/damp): (accepted, message).

        Any request ends autostart: from then on the operator is in charge.
        """
        if name not in REQUESTS:
            return False, f"unknown request '{name}'; valid: {', '.join(REQUESTS)}"
        self._autostart_pending = False
        target, current = REQUESTS[name], self.mode
        if target is current:
            if current is Mode.STAND_UP:
                return True, "already standing" if self.standing(now) else "already standing up"
            return True, f"already {current.value}"
        if target is Mode.DAMPING:
            self._enter(target, now, sensors, "requested")
            return True, "damping: kp = 0, kd = DAMPING_KD"
        if target is Mode.PASSIVE:
            if current in (Mode.STAND_UP, Mode.WALK):
                return False, f"refused: passive from {current.value} would drop the robot; call ~/damp first"
            self._enter(target, now, sensors, "requested")
            return True, "passive: no torque"
        if target is Mode.WALK and not self.standing(now):
            return False, f"refused: walk needs the robot standing (state {current.value}); call ~/stand first"
        stale = self._stale_inputs(sensors, now, target)
        if stale:
            return False, f"refused: {name} needs fresh state ({'; '.join(stale)})"
        self._enter(target, now, sensors, "requested")
        if target is Mode.STAND_UP:
            return True, f"standing up over {self.config.stand_duration:.1f} s"
        return True, "walking"

    def step(self, sensors: Sensors, now: float) -> StepResult:
        """One control tick at `now`: safety checks, autostart, then the command of the current state."""
        if sensors.joints is not None:
            self._last_q = sensors.joints.value[0]

        if self.mode in (Mode.STAND_UP, Mode.WALK):
            held = self._ladder(sensors, now)
            if held is not None:
                return held

        if self._autostart_pending:
            # Wait for a steady stream, not the first message: right after start-up the graph is still
            # discovering its nodes, and a bridge can stall for tens of ms while it does.
            if self._stale_inputs(sensors, now, Mode.WALK):
                self._fresh_since = None
            elif self._fresh_since is None:
                self._fresh_since = now
            settled = self._fresh_since is not None and now - self._fresh_since >= self.config.autostart_settle
            if self.mode is Mode.PASSIVE and settled:
                self._enter(Mode.STAND_UP, now, sensors,
                            f"autostart: state steady for {self.config.autostart_settle:.1f} s")
            elif self.standing(now) and not self._stale_inputs(sensors, now, Mode.WALK):
                self._autostart_pending = False
                self._enter(Mode.WALK, now, sensors, "autostart: stand-up ramp done")

        if self.mode is Mode.WALK:
            result = self._walk(sensors, now)
            if result is not None:
                return result
        return self._result(self._fixed_command(now), sensors)

    def _force_damping(self, now: float, sensors: Sensors, why: str) -> None:
        if self._autostart_pending:
            # Never re-stand on its own after a forced damping: the robot sank, and the operator must look first.
            self._autostart_pending = False
            why += " (autostart stopped: call ~/stand, then ~/walk once it stands, to go on)"
        else:
            why += "; call ~/stand to recover"
        self._enter(Mode.DAMPING, now, sensors, why, unsafe=True)

    def _ladder(self, sensors: Sensors, now: float) -> StepResult | None:
        """The safety rungs of stand_up and walk, before anything else: a held command while the input is
        stale, damping on a long gap or an implausible state; None when the step goes on normally."""
        problem = sensors.implausible()
        if problem is not None:
            self._force_damping(now, sensors, f"implausible state ({problem})")
            return None
        stale = self._stale_inputs(sensors, now, self.mode)
        if not stale:
            if self._hold_since is not None:
                gap = now - self._hold_since
                if self.mode is Mode.STAND_UP:
                    self._mode_since += gap  # the ramp goes on from where it paused
                self._pending_events.append(Event(
                    f"{self.mode.value}: input fresh again after a {gap * 1e3:.0f} ms hold; resuming", unsafe=False,
                    warning=True))
                self._hold_since, self.hold_reason = None, ""
            return None
        gap = self._input_gap(sensors, now)
        # Damping needs the node to have seen the gap itself for the hold's length, not only an old stamp: a node
        # that its own computer stalled (a busy-core `make test` showed 333 ms, the bridge running meanwhile)
        # wakes to an old state with fresh ones queued behind it, and holds instead of dropping the robot. A
        # stream that is really gone still damps, state_damp_timeout - state_timeout after the node noticed.
        held_for = 0.0 if self._hold_since is None else now - self._hold_since
        if gap > self.config.state_damp_timeout and held_for >= self.hold_before_damping:
            self._force_damping(now, sensors, f"stale input ({'; '.join(stale)}; "
                                f"> state_damp_timeout {self.config.state_damp_timeout * 1e3:.0f} ms)")
            return None
        if self._hold_since is None:
            self._hold_since = now
            self.holds += 1
            self.hold_reason = "; ".join(stale)
            self._pending_events.append(Event(
                f"{self.mode.value}: stale input ({self.hold_reason}; > state_timeout "
                f"{self.config.state_timeout * 1e3:.0f} ms): holding the last command, damping after "
                f"{self.config.state_damp_timeout * 1e3:.0f} ms", unsafe=False, warning=True))
        return self._result(self._held(), sensors, held=True)

    @property
    def hold_before_damping(self) -> float:
        """s the node holds on stale input, by its own clock, before a long gap may damp."""
        return self.config.state_damp_timeout - self.config.state_timeout

    def _input_gap(self, sensors: Sensors, now: float) -> float:
        """Age of the oldest input the current mode needs; infinite when one never arrived."""
        needed = [sensors.joints] + ([sensors.imu, sensors.feet] if self.mode is Mode.WALK else [])
        return max(math.inf if r is None else r.age(now) for r in needed)

    def _held(self) -> JointTargets:
        if self.mode is Mode.STAND_UP:
            return self._ramp_command(self._hold_since)
        return self._held_command

    def _ramp_command(self, now: float) -> JointTargets:
        return JointTargets.hold(self._ramp.target(now - self._mode_since), spec.STAND_KP, spec.STAND_KD)

    def _fixed_command(self, now: float) -> JointTargets:
        if self.mode is Mode.STAND_UP:
            return self._ramp_command(now)
        if self.mode is Mode.DAMPING:
            return JointTargets.damping(self._last_q)
        return JointTargets.passive(self._last_q)

    def _result(self, command: JointTargets, sensors: Sensors, **extra) -> StepResult:
        events, self._pending_events = tuple(self._pending_events), []
        stamp = sensors.joints.stamp if sensors.joints is not None else None
        return StepResult(command=command, mode=self.mode, state_stamp=stamp, events=events, **extra)

    def _walk(self, sensors: Sensors, now: float) -> StepResult | None:
        """The policy step; None (after switching to damping) when the robot or the policy output is unsafe."""
        q, dq = sensors.joints.value
        quat, gyro = sensors.imu.value
        (force,) = sensors.feet.value
        tilt = float(attitude.tilt(quat))
        if tilt > spec.FALL_TILT:
            self._force_damping(now, sensors, f"trunk tilted {math.degrees(tilt):.0f} deg "
                                f"(> {math.degrees(spec.FALL_TILT):.0f}): fallen")
            return None
        command = self.slew.step(self.commands.current(now), now)
        t0 = time.perf_counter()
        obs = self.pipeline.observe(q[None], dq[None], gyro[None], quat[None], force[None], command[None])
        out = self.actor.act(obs[0], self.pipeline.history[0])
        inference = time.perf_counter() - t0
        if not np.all(np.isfinite(out.action)):
            self._force_damping(now, sensors, "policy produced a non-finite action")
            return None
        self.pipeline.record_action(out.action[None])
        targets = JointTargets(
            q=action_to_target(out.action), dq=np.zeros(spec.NUM_JOINTS), kp=self.actor.kp.copy(),
            kd=self.actor.kd.copy(), tau=np.zeros(spec.NUM_JOINTS),
        )
        self._held_command = targets
        return self._result(targets, sensors, inference_time=inference, action=out.action,
                            status_prob=out.status_prob, latent=out.latent)
