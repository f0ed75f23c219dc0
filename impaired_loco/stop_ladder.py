"""What both bridges do when /joint_commands stop: hold, crouch to a stop, lie down, damp. No ROS.

The policy node cannot tell the sim bridge from the hardware bridge, so both run this one ladder, timed from the
last command received (the hardware bridge on its monotonic clock, the sim bridge on sim time):

    age <= command_timeout                      follow the command
    .. + hold_timeout            HOLD           the last command's joint targets and gains, its velocity targets
                                                and feed-forward removed: a late policy (a stalled process) resumes
                                                from here without the robot noticing much
    .. + stop_duration           STOP           smoothstep from where the joints are to CROUCH_JOINT_POS with the
    .. + settle_duration                         stand gains, then stay there: a robot walking at 1 m/s comes to a
                                                halt on its four feet, the trunk low
    .. + lie_down_duration       LIE_DOWN       smoothstep to the lying pose
    then                         DAMPING        kp 0, kd DAMPING_KD

Damping is in force at most `LadderConfig.to_damping()` after the last command.

Why a fast crouch (measured in MuJoCo with the shipped policy walking at 1.0 m/s, six gait phases, 'full' model;
tilt = the trunk's angle to the vertical): without steps the feet stop and the trunk pivots over the front feet
unless the friction lets them slide first, which needs the trunk low (tipping starts at a deceleration of g d / h,
d the front feet's distance ahead of the centre of mass, h its height). Damping at the timeout: 72 degrees (issue 25:
56 degrees, trunk at 0.125 m, 0.87 m/s downward). Standing still instead (to the standing pose with the stand gains,
over 0.1-1 s, with any gains from 10/1 to 60/3): 43-180 degrees, most runs over on the nose. Crouching to
CROUCH_JOINT_POS over 0.1 s: 24-42 degrees, stopped within the crouch; over 0.2 s: 33-49. Each 50 ms of holding the
walking pose first adds about 5 degrees (a frozen swing leg): the hold is as short as the stalls allow.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets


# Three quarters of the way from the standing to the lying pose: trunk about 0.11 m above the floor, feet under it.
CROUCH_JOINT_POS: np.ndarray = spec.DEFAULT_JOINT_POS + 0.75 * (spec.LYING_JOINT_POS - spec.DEFAULT_JOINT_POS)


class Rung(enum.Enum):
    HOLD = "hold_last_command"
    STOP = "stop"
    LIE_DOWN = "lie_down"
    DAMPING = "damping"


@dataclass(frozen=True)
class LadderConfig:
    # s holding the last command's pose after command_timeout, before the stop; one value for both bridges: the
    # sim bridge runs in real time beside the policy node (lock-step aside), so a stall of the policy's process is
    # as late on sim time as on the robot's clock. Sized from benchmarks/stall.json (180 s each beside a loaded
    # machine): a late policy's gap is its stall plus up to its 20 ms period, and stalls reached 111 ms at
    # SCHED_FIFO, 134 ms at normal priority; with 0.05 s, command_timeout + hold_timeout (0.15 s) left 19 ms over
    # the first and none over the second, 0.2 s covers stalls up to 180 ms. Each 50 ms held costs the stop at
    # 1 m/s about 5 degrees of pitch (above): test_dead_policy_at_speed, 17-29 degrees with 0.05 s, 23-31 with 0.1.
    hold_timeout: float = 0.1
    stop_duration: float = 0.1  # s from where the joints are to CROUCH_JOINT_POS
    settle_duration: float = 1.0  # s crouched still before lying down
    lie_down_duration: float = 2.0  # s to the lying pose

    def problems(self) -> list[str]:
        return [f"{name} must be a positive number, got {getattr(self, name)}"
                for name in ("hold_timeout", "stop_duration", "settle_duration", "lie_down_duration")
                if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0)]

    def to_damping(self) -> float:
        """Seconds from the start of the hold to damping."""
        return self.hold_timeout + self.stop_duration + self.settle_duration + self.lie_down_duration


@dataclass(frozen=True)
class Ramp:
    start: np.ndarray
    goal: np.ndarray
    t0: float
    duration: float

    def targets(self, now: float) -> tuple[JointTargets, bool]:
        """Smoothstep from start to goal (zero velocity at both ends) with the stand gains; True once finished."""
        u = min(max((now - self.t0) / self.duration, 0.0), 1.0)
        s, ds = u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u) / self.duration
        delta = self.goal - self.start
        n = spec.NUM_JOINTS
        return JointTargets(
            self.start + s * delta, ds * delta, np.full(n, spec.STAND_KP), np.full(n, spec.STAND_KD), np.zeros(n)
        ), u >= 1.0


def held(command: JointTargets) -> JointTargets:
    """The last command as a stance: its position targets and gains, no velocity target, no feed-forward."""
    n = spec.NUM_JOINTS
    return JointTargets(command.q.copy(), np.zeros(n), command.kp.copy(), command.kd.copy(), np.zeros(n))


class StopLadder:
    """One descent from a late command to damping. `begin` at the command timeout, then `targets` every cycle."""

    def __init__(self, config: LadderConfig) -> None:
        problems = config.problems()
        if problems:
            raise ValueError("; ".join(problems))
        self.config = config
        self.rung = Rung.DAMPING
        self._hold: JointTargets | None = None
        self._since = -math.inf
        self._ramp: Ramp | None = None

    @property
    def ramp(self) -> Ramp | None:
        """The ramp of the STOP or LIE_DOWN rung."""
        return self._ramp

    def begin(self, command: JointTargets, now: float) -> str:
        """The command is late: hold it. Returns the message for the log."""
        self.rung, self._hold, self._since, self._ramp = Rung.HOLD, held(command), now, None
        c = self.config
        return (f"holding the last command's pose; stopping in {c.hold_timeout:g} s, lying down and damping "
                f"{c.to_damping():g} s from now unless commands return")

    def targets(self, now: float, q: np.ndarray) -> tuple[JointTargets | None, str | None]:
        """Targets for this cycle (None: damping) and the message of a transition, if one happened now.
        `q` is where the joints are (inside their limits), where the stop and the lie-down start from."""
        c, event = self.config, None
        if self.rung is Rung.HOLD and now - self._since >= c.hold_timeout:
            self.rung, self._since = Rung.STOP, now
            self._ramp = Ramp(np.array(q, dtype=np.float64), CROUCH_JOINT_POS.copy(), now, c.stop_duration)
            event = f"commands still late: crouching to a stop over {c.stop_duration:g} s"
        elif self.rung is Rung.STOP and now - self._since >= c.stop_duration + c.settle_duration:
            self.rung, self._since = Rung.LIE_DOWN, now
            self._ramp = Ramp(np.array(q, dtype=np.float64), spec.LYING_JOINT_POS.copy(), now, c.lie_down_duration)
            event = f"no commands: lying down over {c.lie_down_duration:g} s"
        if self.rung is Rung.HOLD:
            return self._hold, event
        if self.rung is Rung.DAMPING:
            return None, event
        targets, done = self._ramp.targets(now)
        if done and self.rung is Rung.LIE_DOWN:
            self.rung, self._ramp = Rung.DAMPING, None
            return None, "lying down done: damping"
        return targets, event
