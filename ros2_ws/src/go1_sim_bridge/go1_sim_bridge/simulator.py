"""The simulated Go1 behind the sim bridge: stepping, motor-board PD, faults, command timeout, real-time pacing.

No ROS here: `sim_bridge_node` wires this to topics, and the tests drive it directly.

What one physics step does (every 4 ms, spec.PHYSICS_DT), as the Go1 motor boards do at their own rate:
  1. pick the targets: the last command while it is younger than `command_timeout` (sim time), else the rungs of
     impaired_loco.stop_ladder, as on the hardware bridge: hold its pose, crouch to a stop, lie down, damping (kp 0,
     kd DAMPING_KD, tau 0); a command is never held forever, and a fresh one is followed again at any rung;
  2. pass them through `impaired_loco.faults.apply_faults` (what a faulty motor actually runs);
  (a command is taken only through `impaired_loco.safety.static_caps`, the caps the hardware bridge applies too:
  q* in the safe range, |dq*| within VELOCITY_LIMIT, kp <= kp_max, kd <= kd_max, |tau| within TORQUE_LIMIT; the
  state-dependent torque bound is the motor model's own clamp in step 3, as on the robot's motor boards);
  3. tau = `impaired_loco.model.pd_torque(...)` with the measured q, dq of this step, clamped per joint;
  4. mj_step with tau on the 12 torque motors.
The model's actuators are plain torque motors in both variants: `training` turns them into PD servos at load,
which this module undoes (`impaired_loco.model.to_torque_motors`), keeping the training contact and solver
simplifications, so that the sim runs the same physics the policy was trained on while the PD law runs here, as
on the robot.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from impaired_loco import model as go1
from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets
from impaired_loco.faults import FaultMode, apply_faults, describe_faults, faults_in_force, validate_fault_arrays
from impaired_loco.safety import Limits, caps_changed, static_caps
from impaired_loco.stop_ladder import LadderConfig, Rung, StopLadder

INITIAL_POSES: tuple[str, ...] = ("standing", "lying")
# Ground-truth sensors of the model used for odometry; the rest (gyro, accelerometer, touch) are what the robot has.
GYRO_SENSOR: str = "imu_gyro"
ACC_SENSOR: str = "imu_acc"
FOOT_FORCE_SENSORS: tuple[str, ...] = tuple(f"{foot}_force" for foot in spec.FOOT_NAMES)
DIVERGENCE_WARNINGS: tuple[int, ...] = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


@dataclass(frozen=True)
class SimState:
    """What the bridge publishes after a physics step."""

    time: float  # s, simulated
    step: int
    q: np.ndarray  # (12,) rad
    dq: np.ndarray  # (12,) rad/s
    tau: np.ndarray  # (12,) N m applied this step
    quat_wxyz: np.ndarray  # (4,) trunk orientation in the world (odom) frame
    gyro: np.ndarray  # (3,) rad/s, IMU frame
    acc: np.ndarray  # (3,) m/s^2, specific force (includes gravity), IMU frame
    foot_force: np.ndarray  # (4,) N, leg order
    contact: np.ndarray  # (4,) bool
    base_pos: np.ndarray  # (3,) m, trunk origin in the world frame (ground truth)
    base_lin_vel: np.ndarray  # (3,) m/s, in the trunk frame (ground truth)
    base_ang_vel: np.ndarray  # (3,) rad/s, in the trunk frame (ground truth)
    damping: bool  # True when the targets were damping (no fresh command for the whole stop ladder)
    command_age: float  # s since the last command (sim time); inf before any


class Go1Simulator:
    """The MuJoCo Go1 with the motor-board PD law and faults applied at every physics step. Thread-safe setters."""

    def __init__(
        self,
        model_variant: str = "training",
        initial_pose: str = "standing",
        command_timeout: float = 0.1,
        min_solver_iterations: int = 10,
    ) -> None:
        """Raises ValueError for an unknown variant or pose, or a non-positive timeout.

        `min_solver_iterations` raises the Newton solver's iteration cap to at least this (the training variant
        has 4). Newton stops at its tolerance first whenever it converges (about 2 iterations on average while
        standing), so a higher cap only changes the hard steps: with a cap of 4 the training variant diverged
        within 3-10 s of the robot lying on the floor, with 10 it did not in 10 s.
        """
        if initial_pose not in INITIAL_POSES:
            raise ValueError(f"unknown initial_pose '{initial_pose}'; valid: {', '.join(INITIAL_POSES)}")
        if not (math.isfinite(command_timeout) and command_timeout > 0.0):
            raise ValueError(f"command_timeout must be a positive number of seconds, got {command_timeout}")
        self.model_variant = model_variant
        self.model = go1.load_model(model_variant)
        go1.to_torque_motors(self.model)
        self.model.opt.iterations = max(self.model.opt.iterations, min_solver_iterations)
        self.data = mujoco.MjData(self.model)
        self.ids = go1.ModelIds.of(self.model)
        self._gyro = self.ids.sensor[GYRO_SENSOR]
        self._acc = self.ids.sensor[ACC_SENSOR]
        self._feet = [self.ids.sensor[name] for name in FOOT_FORCE_SENSORS]
        self.initial_pose = initial_pose
        self._reset_pose()
        self.command_timeout = command_timeout
        self.steps = 0
        self._lock = threading.Lock()
        self._command: JointTargets | None = None
        self._command_time = -math.inf
        self._fault_mode = np.zeros(spec.NUM_JOINTS, dtype=np.uint8)
        self._fault_lock = np.full(spec.NUM_JOINTS, np.nan)
        self.limits = Limits.of()  # the hardware bridge's default caps (go1_hw_bridge SafetyConfig)
        self.capped_commands = 0  # commands the caps changed (gains, targets beyond the limits)
        self._fault_expiry = np.full(spec.NUM_JOINTS, math.inf)  # sim time each fault ends; inf = until cleared
        self.damping = True
        self.following = False  # the targets are the last command, younger than command_timeout
        self.ladder = StopLadder(LadderConfig())  # the hardware bridge's defaults (its supervisor.* parameters)
        self._active = JointTargets.damping()  # the targets in force, before the faults
        self._pending_event: str | None = None  # a transition made by a setter, told by the next step
        self._passive_damping = self.model.dof_damping[self.ids.qvel_joints].copy()
        self._set_effective(self._active)
        self._tau = np.zeros(spec.NUM_JOINTS)
        self.divergences = 0

    def _reset_pose(self) -> None:
        if self.initial_pose == "standing":
            go1.reset_to_home(self.model, self.data)
        else:
            go1.place_lying(self.model, self.data)

    def _divergence_count(self) -> int:
        # MuJoCo resets the state to qpos0 by itself when it diverges and counts the event in these warnings.
        return sum(int(self.data.warning[w].number) for w in DIVERGENCE_WARNINGS)

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return float(self.data.time)

    def _set_effective(self, targets: JointTargets) -> None:
        self._active = targets
        # Faults change rarely and commands at 50 Hz: combine them once, not at every 250 Hz step.
        self._effective = apply_faults(
            targets.q, targets.dq, targets.kp, targets.kd, targets.tau, self._fault_mode, self._fault_lock
        )
        # The motor boards close their loop at kHz rates, so their kd acts continuously. Evaluated once per 4 ms
        # step it is explicit damping, unstable on the light, folded legs (dt kd / I up to 3.2 > 2 at the damping
        # kd 5; the training variant's solver then diverges). MuJoCo's Euler integrator integrates joint damping
        # implicitly: kd goes there, and `step` adds kd dq back to the motor command, so the torque applied is
        # the PD law's with its damping term evaluated at the end of the step instead of the start.
        self.model.dof_damping[self.ids.qvel_joints] = self._passive_damping + self._effective[3]

    def set_command(self, targets: JointTargets) -> str | None:
        """Take a new command, received now (sim time). None when taken; else why it was refused.

        A refused command also drops the previous one: the robot goes to damping rather than holding a command
        whose successor was garbage.
        """
        problem = targets.problem()
        with self._lock:
            if problem is not None:
                self._command, self._command_time = None, -math.inf
                if not self.damping:
                    self._pending_event = "no valid command: damping"
                self._to_damping()
                return problem
            capped = static_caps(targets, self.limits)
            if any(caps_changed(targets, capped).values()):
                self.capped_commands += 1
            self._command, self._command_time = capped, self.time
            if self.following:
                self._set_effective(capped)
        return None

    def set_faults(self, mode: np.ndarray, lock_position: np.ndarray, expiry: np.ndarray | None = None) -> str | None:
        """Take the faults in force (FaultState arrays) and when each ends in sim time (faults.fault_expiry;
        None = until cleared). A fault whose end has passed is not taken. None when taken; else why they were
        refused (kept old)."""
        problem = validate_fault_arrays(mode, lock_position)
        if problem is not None:
            return problem
        expiry = np.full(spec.NUM_JOINTS, math.inf) if expiry is None else np.asarray(expiry, dtype=np.float64)
        with self._lock:
            self._fault_mode, self._fault_lock = faults_in_force(mode, lock_position, expiry, self.time)
            self._fault_expiry = expiry.copy()
            self._set_effective(self._targets())
        return None

    def _expire_faults(self) -> str | None:
        """Clear the timed faults whose end has come (the lock is held); a message when one ended."""
        over = (self._fault_mode != FaultMode.NORMAL) & (self._fault_expiry <= self.time)
        if not over.any():
            return None
        self._fault_mode, self._fault_lock = faults_in_force(self._fault_mode, self._fault_lock, self._fault_expiry,
                                                              self.time)
        self._set_effective(self._targets())
        ended = ", ".join(spec.JOINT_SHORT_NAMES[i] for i in np.flatnonzero(over))
        return (f"fault duration over at t = {self.time:.3f} s: cleared {ended} (the bridge's own expiry); "
                f"faults in force: {describe_faults(self._fault_mode, self._fault_lock)}")

    @property
    def faults(self) -> tuple[np.ndarray, np.ndarray]:
        """(mode, lock_position) in force."""
        with self._lock:
            return self._fault_mode.copy(), self._fault_lock.copy()

    def command_age(self) -> float:
        """Seconds of sim time since the last command was taken; inf before any."""
        return self.time - self._command_time

    def _targets(self) -> JointTargets:
        return self._active

    def _to_damping(self) -> None:
        self.following, self.damping, self.ladder.rung = False, True, Rung.DAMPING
        self._set_effective(JointTargets.damping())

    def _pick_targets(self) -> str | None:
        """Step 1 of the module docstring (the lock is held); the message of a transition, if any."""
        told, self._pending_event = self._pending_event, None
        fresh = self._command is not None and self.command_age() <= self.command_timeout
        if fresh:
            if self.following:
                return told
            self.following, self.damping = True, False
            self._set_effective(self._command)
            return "fresh command: following commands"
        event = told
        if self.following:
            self.following = False
            event = (f"last command is {self.command_age():.3f} s old (timeout {self.command_timeout} s): "
                     + self.ladder.begin(self._command, self.time))
        if self.ladder.rung is Rung.DAMPING and self.damping:
            return event
        q = np.clip(self.data.qpos[self.ids.qpos_joints], spec.SAFE_POSITION_LOWER, spec.SAFE_POSITION_UPPER)
        targets, change = self.ladder.targets(self.time, q)
        if targets is None:
            self.damping = True
            targets = JointTargets.damping()
        if targets is not self._active:
            self._set_effective(targets)
        return event or change

    def step(self) -> tuple[SimState, str | None]:
        """Advance one physics step; returns the state after it and, on a damping transition, a message."""
        event = None
        with self._lock:
            expired = self._expire_faults()
            event = self._pick_targets()
            q_t, dq_t, kp, kd, tau_ff, limit = self._effective
            q = self.data.qpos[self.ids.qpos_joints]
            dq = self.data.qvel[self.ids.qvel_joints]
            self._tau = go1.pd_torque(q_t, dq_t, kp, kd, tau_ff, q, dq, limit)
            self.data.ctrl[:] = self._tau + kd * dq  # the implicit joint damping takes kd dq off again
            time_before = self.data.time
            mujoco.mj_step(self.model, self.data)
            self.steps += 1
            if self._divergence_count() > 0:
                # Put the robot back where it started, in damping, rather than in MuJoCo's default pose, and
                # do not resume the command that led here: the next fresh command does.
                self.divergences += 1
                self._reset_pose()  # also zeroes MuJoCo's warning counters
                self.data.time = time_before + self.model.opt.timestep  # sim time stays monotonic
                self._command, self._command_time = None, -math.inf
                self._to_damping()
                event = (
                    f"physics diverged at t = {self.time:.3f} s ('{self.model_variant}' model): robot reset to "
                    "its initial pose, damping until the next command"
                )
            if expired is not None:
                event = expired if event is None else f"{event}; {expired}"
            return self.state(), event

    def state(self) -> SimState:
        """The current state (after the last step)."""
        d = self.data
        quat = d.qpos[3:7].copy()
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, quat)
        # Free joint: qvel[0:3] is the linear velocity in the world frame, qvel[3:6] the angular one in the body
        # frame; the odometry twist is in the body (child) frame (REP-105).
        lin_body = rot.reshape(3, 3).T @ d.qvel[0:3]
        force = np.array([d.sensordata[s][0] for s in self._feet])
        return SimState(
            time=float(d.time),
            step=self.steps,
            q=d.qpos[self.ids.qpos_joints].copy(),
            dq=d.qvel[self.ids.qvel_joints].copy(),
            tau=self._tau.copy(),
            quat_wxyz=quat,
            gyro=d.sensordata[self._gyro].copy(),
            acc=d.sensordata[self._acc].copy(),
            foot_force=force,
            contact=force > spec.FOOT_CONTACT_FORCE,
            base_pos=d.qpos[0:3].copy(),
            base_lin_vel=lin_body,
            base_ang_vel=d.qvel[3:6].copy(),
            damping=self.damping,
            command_age=self.command_age(),
        )

    def active_fault_count(self) -> int:
        """How many joints are faulty."""
        with self._lock:
            return int(np.count_nonzero(self._fault_mode != FaultMode.NORMAL))


class RtfMeter:
    """Real-time factor, simulated seconds per wall-clock second, between successive samples."""

    def __init__(self) -> None:
        self._last: tuple[float, float] | None = None

    def sample(self, sim_time: float, wall_time: float) -> float | None:
        """RTF since the previous sample; None on the first sample or when no wall time has passed."""
        last, self._last = self._last, (sim_time, wall_time)
        if last is None or wall_time <= last[1]:
            return None
        return (sim_time - last[0]) / (wall_time - last[1])


class DeadlineClock:
    """Sleeps until absolute deadlines t0 + k * period, so that sleep jitter does not accumulate into drift.

    When the loop falls more than `max_lag` behind (a stall, a loaded machine), it drops the missed deadlines and
    restarts from now instead of running a burst of steps to catch up; `resyncs` counts those.
    """

    def __init__(
        self,
        period: float,
        max_lag: float,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.period = period
        self.max_lag = max_lag
        self._clock = clock
        self._sleep = sleep
        self._t0 = 0.0
        self._k = 0
        self.resyncs = 0

    def start(self) -> None:
        """Count deadlines from now."""
        self._t0, self._k = self._clock(), 0

    def wait_next(self) -> None:
        """Block until the next deadline."""
        self._k += 1
        deadline = self._t0 + self._k * self.period
        now = self._clock()
        if now - deadline > self.max_lag:
            self._t0, self._k = now, 0
            self.resyncs += 1
            return
        if deadline > now:
            self._sleep(deadline - now)


StepCallback = Callable[[SimState], None]


class PhysicsLoop:
    """Runs the simulator on its own thread: in real time (scaled by `realtime_factor`) or in lock-step.

    A callback that raises stops the thread; `error` says why and `on_error` is told.
    Lock-step: each `submit` advances exactly CONTROL_DECIMATION physics steps with that command, in order, and
    nothing moves in between; while waiting, the current state is re-sent every `idle_period` wall seconds so
    that a controller that waits for a first state gets one.
    """

    def __init__(
        self,
        sim: Go1Simulator,
        on_step: StepCallback,
        lockstep: bool = False,
        realtime_factor: float = 1.0,
        on_event: Callable[[str], None] = lambda message: None,
        on_error: Callable[[Exception], None] = lambda err: None,
        idle_period: float = 0.1,
    ) -> None:
        if not (math.isfinite(realtime_factor) and realtime_factor > 0.0):
            raise ValueError(f"realtime_factor must be a positive number, got {realtime_factor}")
        self.sim = sim
        self.lockstep = lockstep
        self._on_step = on_step
        self._on_event = on_event
        self._on_error = on_error
        self.error: str | None = None  # why the thread stopped, when a callback raised
        self._period = spec.PHYSICS_DT / realtime_factor
        self._idle_period = idle_period
        self._pending: collections.deque[JointTargets] = collections.deque()
        self._wake = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="physics", daemon=True)
        # Up to 25 periods (0.1 s at 1x) late: catch up; beyond: resync (DeadlineClock).
        self.clock = DeadlineClock(self._period, max_lag=25 * self._period)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the thread and wait for it."""
        self._stop.set()
        with self._wake:
            self._wake.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def submit(self, targets: JointTargets) -> str | None:
        """Hand a command to the simulator; in lock-step also queue its CONTROL_DECIMATION steps."""
        if not self.lockstep:
            return self.sim.set_command(targets)
        problem = targets.problem()
        if problem is None:
            with self._wake:
                self._pending.append(targets)
                self._wake.notify_all()
        return problem

    def _step_once(self) -> None:
        state, event = self.sim.step()
        if event is not None:
            self._on_event(event)
        self._on_step(state)

    def _run(self) -> None:
        try:
            if self.lockstep:
                self._run_lockstep()
                return
            self.clock.start()
            while not self._stop.is_set():
                self._step_once()
                self.clock.wait_next()
        except Exception as err:  # a callback failed: stop stepping (consumers see the state go stale) and say why
            self.error = f"{type(err).__name__}: {err}"
            self._on_error(err)

    def _run_lockstep(self) -> None:
        self._on_step(self.sim.state())
        while not self._stop.is_set():
            with self._wake:
                self._wake.wait_for(lambda: self._pending or self._stop.is_set(), timeout=self._idle_period)
                targets = self._pending.popleft() if self._pending else None
            if self._stop.is_set():
                return
            if targets is None:
                self._on_step(self.sim.state())  # idle: re-send, so that a controller waiting for a state gets one
                continue
            self.sim.set_command(targets)
            for _ in range(spec.CONTROL_DECIMATION):
                self._step_once()
