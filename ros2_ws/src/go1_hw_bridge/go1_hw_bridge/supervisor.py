"""What the bridge sends each cycle: the mode machine, watchdogs, e-stop latch, stand/lie ramps, faults. No ROS.

Modes (the bridge starts in DAMPING and only an explicit request leaves it):

    DAMPING --stand_up--> STAND_UP --(ramp done)--> HOLD --enable_commands--> COMMAND
    HOLD, COMMAND, STAND_UP --lie_down--> LIE_DOWN --(ramp done)--> DAMPING
    DAMPING --enable_commands--> COMMAND      (a policy that ramps the robot up itself)
    COMMAND --(no command for command_timeout)--> COMMAND_LATE --(commands back)--> COMMAND
    COMMAND_LATE --(hold_timeout)--> STOPPING --(stop_duration + settle_duration)--> LIE_DOWN

A late or dead policy descends impaired_loco.stop_ladder, the sim bridge's ladder too: COMMAND_LATE holds the last
command's pose (its velocity targets and feed-forward removed) and goes back to COMMAND when the followed
publisher's commands return within `hold_timeout` (a stalled process, not a dead one) and are no jump; STOPPING
crouches fast to a low stance with the stand gains and stays there, so that a robot walking at speed halts on its
feet instead of tipping over (measured: impaired_loco.stop_ladder); then it lies down and damps, all within
`command_timeout` + the ladder's `to_damping()`.

`enable_commands` hands over only when the latest /joint_commands is fresh and its position targets are within
`handover_max_error` of the measured joints, so that switching never makes the robot jump; from HOLD the command
must also be stiff on every joint (a passive or damping command would drop the standing robot).

One command source: every command carries its publisher's id (the node passes the DDS publisher GID; where
rclpy's message info has none, as on Jazzy, the GID of the topic's only publisher, or AMBIGUOUS while there
are several: then no command is followed).
`enable_commands` needs exactly one publisher with a fresh command and follows that one from then on; commands
of any other publisher are refused and counted (`foreign_commands`), never followed. `handover` (in COMMAND)
switches to the one other publisher with a fresh command, under the same jump check. Commands whose stamp is
older than `command_timeout` or more than `future_tolerance` ahead are refused (a replayed bag, a wrong clock).

Everything that goes wrong ends in DAMPING (kp 0, kd DAMPING_KD, tau 0), is counted, and is kept as the last
event: no command for the whole ladder (above); no robot state for `state_timeout` (any mode); a
command or fault message that does not validate (any mode); a safety trip (power protection, tilt); an
implausible robot state, a loss of the state stream or an error in the loop (`trip`, called by the loop). Only an
operator's request leaves DAMPING: nothing re-enables itself when the state comes back. The last
command is held only for `hold_timeout`. `estop` also latches: every request except `damp` is refused until
`estop_reset`.

Faults (impaired_loco.faults.apply_faults) act on every active source (ramps, hold, policy). In damping only
the zero-torque fault acts (impaired_loco.faults.remove_torque: kp = kd = 0 on that joint, as in training and the
sim bridge); a locked joint is not emulated there, since that would be a stiff hold. The torque limit apply_faults returns for a locked joint
(a jammed gearbox in simulation) is not used: a real motor cannot exceed the safety layer's limit.
The safety layer filters every output, damping included.
"""

from __future__ import annotations

import enum
import math
import threading
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets
from impaired_loco.faults import FaultMode, apply_faults, describe_faults, remove_torque, validate_fault_arrays
from impaired_loco.stop_ladder import LadderConfig, Rung, StopLadder
from impaired_loco.stop_ladder import Ramp as _Ramp

from go1_hw_bridge.safety import SafetyLayer, SafetyResult
from go1_hw_bridge.signals import RobotState


class Mode(enum.Enum):
    DAMPING = "damping"
    STAND_UP = "stand_up"
    HOLD = "hold"
    LIE_DOWN = "lie_down"
    COMMAND = "command"
    COMMAND_LATE = "command_late"  # holding the last command's pose (impaired_loco.stop_ladder)
    STOPPING = "stopping"  # crouching to a low stance, then still, before lying down


REQUESTS: tuple[str, ...] = (
    "stand_up", "lie_down", "damp", "enable_commands", "handover", "estop", "estop_reset",
)
ANONYMOUS: bytes = b""  # source id of a caller without one (in-process use)
AMBIGUOUS: bytes = b"\x00several"  # source id when the middleware cannot tell which of several publishers sent it
MAX_SOURCES: int = 8  # publishers remembered for enable_commands / handover (oldest forgotten first)


@dataclass(frozen=True)
class SupervisorConfig:
    command_timeout: float = 0.1  # s without /joint_commands in COMMAND mode before holding the last one
    hold_timeout: float = LadderConfig.hold_timeout  # s holding it before stopping (a late policy resumes)
    stop_duration: float = LadderConfig.stop_duration  # s from the joints' pose to the crouch
    settle_duration: float = LadderConfig.settle_duration  # s crouched still before lying down
    state_timeout: float = 0.05  # s without a valid robot state before damping
    stand_up_duration: float = 2.0  # s, ramp from the measured pose to DEFAULT_JOINT_POS
    lie_down_duration: float = 2.0  # s, ramp from the measured pose to LYING_JOINT_POS
    handover_max_error: float = 0.3  # rad between command and measured position allowed by enable_commands
    future_tolerance: float = 0.05  # s a command's stamp may lie ahead of our clock (clock offset between hosts)

    def problems(self) -> list[str]:
        return [
            f"{name} must be a positive number, got {getattr(self, name)}"
            for name in ("command_timeout", "state_timeout", "stand_up_duration", "lie_down_duration",
                         "handover_max_error", "future_tolerance", "hold_timeout", "stop_duration", "settle_duration")
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0)
        ] + [
            f"{name} must be at least 5 ms (a few loop cycles), got {getattr(self, name)}"
            for name in ("command_timeout", "state_timeout") if 0.0 < getattr(self, name) < 0.005
        ]


@dataclass(frozen=True)
class CycleOutput:
    targets: JointTargets  # filtered by the safety layer: what goes to the transport
    mode: Mode
    command_seq: int | None  # sequence number of the /joint_commands message in `targets`, if any
    command_time: float | None  # when that message was received (monotonic s)
    power: float  # W, PowerProtect's measured power (nan without state)


class Supervisor:
    """Thread-safe: ROS callbacks submit commands, faults and requests; the loop thread calls `step`."""

    def __init__(self, config: SupervisorConfig, safety: SafetyLayer, cycle_period: float = spec.LOWLEVEL_DT) -> None:
        """`cycle_period`: how often `step` runs. A watchdog trips on the last cycle before its timeout runs
        out, so that damping is in force when the timeout has passed, not up to a cycle later."""
        problems = config.problems()
        if problems:
            raise ValueError("; ".join(problems))
        self.config = config
        self.safety = safety
        self._command_limit = config.command_timeout - cycle_period
        self._state_limit = config.state_timeout - cycle_period
        self._lock = threading.Lock()
        self.mode = Mode.DAMPING
        self.estopped = False
        self.release_hint = "call /estop_reset"  # how an operator releases the e-stop (the node's authority)
        self.state: RobotState | None = None
        self.state_ok = False
        self._command: JointTargets | None = None
        self._command_time = -math.inf
        self.command_seq = 0
        self.source: bytes | None = None  # the publisher followed, once enable_commands has chosen one
        self._latest: dict[bytes, tuple[JointTargets, float]] = {}  # newest valid command of each publisher
        self._ramp: _Ramp | None = None
        self._ladder = StopLadder(self.ladder_config())
        self._late_since = -math.inf  # when the last command before a late one was received
        self._resume_refused = False  # a returning command was a jump: said once, not resumed
        n = spec.NUM_JOINTS
        self._fault_mode = np.zeros(n, dtype=np.uint8)
        self._fault_lock = np.full(n, np.nan)
        self._fault_expiry = np.full(n, math.inf)
        self._now = -math.inf
        self._candidate: bytes = ANONYMOUS
        self.counters: Counter[str] = Counter()
        self.events: deque[str] = deque(maxlen=64)  # drained by the node for its log
        self.last_event = "started in damping"

    def ladder_config(self) -> LadderConfig:
        c = self.config
        return LadderConfig(c.hold_timeout, c.stop_duration, c.settle_duration, c.lie_down_duration)

    # --- inputs (ROS threads) ---------------------------------------------------------------------------
    def submit_command(self, targets: JointTargets, now: float, source: bytes = ANONYMOUS,
                       stamp_age: float = 0.0) -> tuple[str, str] | None:
        """Store a /joint_commands message from publisher `source`, stamped `stamp_age` s ago.

        Returns None when stored as the command followed (or to be chosen by enable_commands), else
        (counter, why refused). An invalid command of the followed publisher (or of any, before one is
        followed) also sends the robot to damping; others' are refused without touching the robot."""
        kind, problem = "invalid_commands", targets.problem()
        if problem is None and not stamp_age <= self.config.command_timeout:
            kind, problem = "stale_commands", f"stamped {stamp_age:.3f} s ago (timeout {self.config.command_timeout} s)"
        elif problem is None and stamp_age < -self.config.future_tolerance:
            kind, problem = "future_commands", f"stamped {-stamp_age:.3f} s in the future"
        with self._lock:
            foreign = self.source is not None and source != self.source
            if problem is None:
                self._remember(source, targets, now)
            if foreign:
                self.counters["foreign_commands"] += 1
                return "foreign_commands", problem or "from a publisher other than the one followed (~/handover)"
            if problem is not None:
                self.counters[kind] += 1
                if kind == "invalid_commands":
                    self._to_damping(f"rejected /joint_commands: {problem}")
                return kind, problem
            self._command, self._command_time = targets, now
            self.command_seq += 1
        return None

    def _remember(self, source: bytes, targets: JointTargets, now: float) -> None:
        self._latest.pop(source, None)
        if len(self._latest) >= MAX_SOURCES:
            self._latest.pop(next(iter(self._latest)))
        self._latest[source] = (targets, now)

    def trip(self, counter: str, message: str) -> None:
        """Something outside the supervisor went wrong (implausible state, state stream lost, loop error):
        count it and go to damping, which only an operator's request leaves."""
        with self._lock:
            self.counters[counter] += 1
            if self.mode is not Mode.DAMPING or self.last_event != message:
                self._to_damping(message)

    def set_faults(
        self, mode: np.ndarray, lock: np.ndarray, duration: np.ndarray, elapsed: np.ndarray, now: float
    ) -> str | None:
        """Faults in force from a FaultState: per joint its `duration` (s, 0 = until cleared) and the time
        `elapsed` since its onset (s, on the publisher's clock). An invalid message sends the robot to damping."""
        problem = validate_fault_arrays(mode, lock)
        duration, elapsed = np.asarray(duration, dtype=np.float64), np.asarray(elapsed, dtype=np.float64)
        if problem is None and (duration.shape != (spec.NUM_JOINTS,) or elapsed.shape != (spec.NUM_JOINTS,)):
            problem = f"fault durations and onsets must have {spec.NUM_JOINTS} entries"
        elif problem is None and not (np.all(np.isfinite(duration)) and np.all(duration >= 0.0)):
            problem = f"fault durations must be finite and >= 0 (0 = until cleared), got {duration.tolist()}"
        elif problem is None and not np.all(np.isfinite(elapsed)):
            problem = "fault onsets must be finite times"
        with self._lock:
            if problem is not None:
                self.counters["invalid_faults"] += 1
                self._to_damping(f"rejected /faults: {problem}")
                return problem
            self._fault_mode = np.asarray(mode, dtype=np.uint8).copy()
            self._fault_lock = np.asarray(lock, dtype=np.float64).copy()
            self._fault_expiry = np.where(duration > 0.0, now + duration - elapsed, math.inf)
            self._event(f"faults in force: {describe_faults(self._fault_mode, self._fault_lock)}")
        return None

    def request(self, name: str, now: float) -> tuple[bool, str]:
        """One of REQUESTS (the node's services); returns (accepted, message)."""
        if name not in REQUESTS:
            return False, f"unknown request '{name}'; valid: {', '.join(REQUESTS)}"
        with self._lock:
            if name == "damp":
                self._to_damping("damping requested")
                return True, "damping"
            if name == "estop":
                self.counters["estops"] += 1
                self.estopped = True
                self._to_damping(f"E-STOP: damping latched until released ({self.release_hint})")
                return True, f"e-stop latched: damping until released ({self.release_hint})"
            if name == "estop_reset":
                if not self.estopped:
                    return True, "no e-stop was latched"
                self.estopped = False
                self._event("e-stop reset; still in damping until a request")
                return True, "e-stop reset; the robot stays in damping"
            refusal = self._refusal(name, now)
            if refusal is not None:
                return False, refusal
            if name in ("enable_commands", "handover"):
                command = self._command
                self.source, (self._command, self._command_time) = self._candidate, self._latest[self._candidate]
                if self._command is not command:
                    self.command_seq += 1
                self.mode, self._ramp = Mode.COMMAND, None
                who = f"publisher {self.source.hex()[:16] or 'anonymous'}"
                self._event(f"following /joint_commands from {who}" + (" (handover)" if name == "handover" else ""))
                return True, f"following /joint_commands from {who}"
            # From where the joints are, inside the safe limits (a lying Go1's calves rest beyond the SDK limit).
            start = np.clip(self.state.q, *self.safety.config.position_bounds())
            stand = name == "stand_up"
            goal = spec.DEFAULT_JOINT_POS if stand else spec.LYING_JOINT_POS
            duration = self.config.stand_up_duration if stand else self.config.lie_down_duration
            self._ramp = _Ramp(start, goal.copy(), now, duration)
            self.mode = Mode.STAND_UP if stand else Mode.LIE_DOWN
            self._event(f"{name} over {duration:g} s")
            return True, f"{name} over {duration:g} s"

    def _refusal(self, name: str, now: float) -> str | None:
        """Why `name` (stand_up, lie_down, enable_commands) cannot be done now; None when it can."""
        if self.estopped:
            return f"e-stop is latched: release it first ({self.release_hint})"
        if not self.state_ok or self.state is None:
            return "no fresh robot state"
        allowed = {
            "stand_up": (Mode.DAMPING, Mode.LIE_DOWN),
            "lie_down": (Mode.STAND_UP, Mode.HOLD, Mode.COMMAND),
            "enable_commands": (Mode.DAMPING, Mode.HOLD),
            "handover": (Mode.COMMAND,),
        }[name]
        if self.mode not in allowed:
            return f"{name} is not possible in mode {self.mode.value} (only from {', '.join(m.value for m in allowed)})"
        tilt, limit = self.state.tilt(), self.safety.config.tilt_limit_deg
        if tilt is not None and limit > 0.0 and math.degrees(tilt) > limit:
            return f"the trunk is tilted {math.degrees(tilt):.0f} deg (limit {limit:.0f} deg)"
        if name not in ("enable_commands", "handover"):
            return None
        fresh = [s for s, (_, t) in self._latest.items()
                 if now - t <= self.config.command_timeout and (name == "enable_commands" or s != self.source)]
        if len(fresh) != 1:
            if fresh:
                return (f"{len(fresh)} publishers send /joint_commands: stop all but one (only one source is "
                        "followed)")
            if not self._latest:
                return "no /joint_commands yet"
            age = now - max(t for _, t in self._latest.values())
            return (f"no fresh /joint_commands (last {age:.2f} s ago)" if name == "enable_commands"
                    else "no other publisher sends fresh /joint_commands")
        if fresh[0] == AMBIGUOUS:
            return "several publishers on /joint_commands and no way to tell their messages apart: stop all but one"
        self._candidate = fresh[0]
        command = self._latest[self._candidate][0]
        stiff = command.kp > 0.0
        if self.mode in (Mode.HOLD, Mode.COMMAND) and not stiff.all():
            limp = spec.JOINT_SHORT_NAMES[int(np.argmin(stiff))]
            return f"/joint_commands has kp 0 on {limp}: switching from {self.mode.value} would drop the robot"
        error = np.where(stiff, np.abs(command.q - self.state.q), 0.0)
        worst = int(np.argmax(error))
        if error[worst] > self.config.handover_max_error:
            return (
                f"/joint_commands targets {spec.JOINT_SHORT_NAMES[worst]} {error[worst]:.2f} rad away from where it "
                f"is (max {self.config.handover_max_error} rad): switching would make the robot jump"
            )
        return None

    # --- the cycle (loop thread) ------------------------------------------------------------------------
    def step(self, now: float, new_state: RobotState | None) -> CycleOutput:
        """Targets for this cycle; `new_state` is a state received since the last call, if any."""
        with self._lock:
            self._now = now
            if new_state is not None:
                self.state = new_state
            self._watch(now)
            raw, seq = self._source(now)
            result = self.safety.filter(raw, self.state if self.state_ok else None)
            if result.trip is not None and self.mode is not Mode.DAMPING:
                self.counters[f"{result.trip.kind}_trips"] += 1
                self._to_damping(result.trip.message)
                raw, seq = self._damping(), None
                result = SafetyResult(self.safety.limit(raw, self.state if self.state_ok else None), None, result.power)
            command_time = self._command_time if seq is not None else None
            return CycleOutput(result.targets, self.mode, seq, command_time, result.power)

    def _watch(self, now: float) -> None:
        age = math.inf if self.state is None else now - self.state.stamp
        ok = age <= self._state_limit
        if self.state_ok and not ok:
            self.counters["state_timeouts"] += 1
            self._to_damping(f"no robot state for {age * 1e3:.0f} ms")
        elif ok and not self.state_ok:
            self._event("robot state received")
        self.state_ok = ok
        late = now - self._command_time > self._command_limit
        if self.mode is Mode.COMMAND and late:
            self.counters["command_timeouts"] += 1
            self.mode, self._late_since, self._resume_refused = Mode.COMMAND_LATE, self._command_time, False
            self._event(f"no /joint_commands for {(now - self._command_time) * 1e3:.0f} ms: "
                        + self._ladder.begin(self._command, now))
        elif self.mode is Mode.COMMAND_LATE and not late and self.state_ok:
            self._resume(now)

    def _resume(self, now: float) -> None:
        """The followed publisher's commands are back while the last one is held: follow them unless the new one
        is a jump from where the joints are."""
        stiff = self._command.kp > 0.0
        error = np.where(stiff, np.abs(self._command.q - self.state.q), 0.0)
        worst = int(np.argmax(error))
        gap = (self._command_time - self._late_since) * 1e3
        if error[worst] <= self.config.handover_max_error:
            self.counters["late_commands_resumed"] += 1
            self.mode = Mode.COMMAND
            self._event(f"/joint_commands back after {gap:.0f} ms: following them again")
        elif not self._resume_refused:
            self.counters["late_commands_refused"] += 1
            self._resume_refused = True
            self._event(f"/joint_commands back after {gap:.0f} ms but {spec.JOINT_SHORT_NAMES[worst]} "
                        f"{error[worst]:.2f} rad from where it is (max {self.config.handover_max_error} rad): "
                        "not followed, the robot stops")

    def _source(self, now: float) -> tuple[JointTargets, int | None]:
        if self.mode is Mode.DAMPING or not self.state_ok:
            return self._damping(), None
        seq = None
        if self.mode is Mode.COMMAND:
            targets, seq = self._command, self.command_seq
        elif self.mode in (Mode.COMMAND_LATE, Mode.STOPPING):
            targets, event = self._ladder.targets(now, np.clip(self.state.q, *self.safety.config.position_bounds()))
            if event is not None:
                self._event(event)
            if self._ladder.rung is Rung.STOP:
                self.mode = Mode.STOPPING
            elif self._ladder.rung is Rung.LIE_DOWN:  # the operator's lie_down from here on (damp still works)
                self.mode, self._ramp = Mode.LIE_DOWN, self._ladder.ramp
        elif self.mode is Mode.HOLD:
            n = spec.NUM_JOINTS
            targets = JointTargets(
                spec.DEFAULT_JOINT_POS.copy(), np.zeros(n), np.full(n, spec.STAND_KP), np.full(n, spec.STAND_KD),
                np.zeros(n),
            )
        else:
            targets, done = self._ramp.targets(now)
            if done:
                finished = self.mode
                self.mode = Mode.HOLD if finished is Mode.STAND_UP else Mode.DAMPING
                self._ramp = None
                self._event(f"{finished.value} done: {self.mode.value}")
                if self.mode is Mode.DAMPING:
                    return self._damping(), None
        return self._with_faults(targets, now), seq

    def _with_faults(self, t: JointTargets, now: float) -> JointTargets:
        modes = np.where(self._fault_expiry > now, self._fault_mode, FaultMode.NORMAL)
        if not modes.any():
            return t
        q, dq, kp, kd, tau, _ = apply_faults(t.q, t.dq, t.kp, t.kd, t.tau, modes, self._fault_lock)
        return JointTargets(q, dq, kp, kd, tau)

    def _damping(self) -> JointTargets:
        t = JointTargets.damping(None if self.state is None else self.state.q)
        modes = np.where(self._fault_expiry > self._now, self._fault_mode, FaultMode.NORMAL)
        kp, kd, tau = remove_torque(t.kp, t.kd, t.tau, modes)
        return JointTargets(t.q, t.dq, kp, kd, tau)

    def _to_damping(self, reason: str) -> None:
        self.mode, self._ramp = Mode.DAMPING, None
        self._event(reason)

    def _event(self, message: str) -> None:
        self.last_event = message
        self.events.append(message)

    # --- reporting --------------------------------------------------------------------------------------
    def status(self, now: float) -> dict[str, object]:
        """A consistent snapshot for /diagnostics."""
        with self._lock:
            modes = np.where(self._fault_expiry > now, self._fault_mode, FaultMode.NORMAL)
            return {
                "mode": self.mode.value,
                "estop": self.estopped,
                "state_ok": self.state_ok,
                "state_age": math.inf if self.state is None else now - self.state.stamp,
                "command_age": now - self._command_time,
                "commands_received": self.command_seq,
                "command_source": "none" if self.source is None else (self.source.hex()[:16] or "anonymous"),
                "command_publishers": len(self._latest),
                "faults": describe_faults(modes, self._fault_lock),
                "last_event": self.last_event,
                "counters": dict(self.counters),
                "power_count": self.safety.power_count,
            }

    def drain_events(self) -> list[str]:
        with self._lock:
            out = list(self.events)
            self.events.clear()
            return out
