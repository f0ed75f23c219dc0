"""The safety layer in front of every transport: limits on what is sent, and checks that trip to damping. No ROS.

Every cycle, whatever the source of the targets (policy, stand-up ramp, damping), `SafetyLayer.filter`:

1. applies the static caps (impaired_loco.safety.static_caps, which the sim bridge applies too): q* inside
   robot_spec's SAFE_POSITION_LOWER/UPPER (minus a margin, the clamp applied last), |dq*| within VELOCITY_LIMIT,
   kp/kd capped, |tau| and what the velocity target adds on its own, |kd dq*|, within TORQUE_LIMIT x
   `torque_limit_scale`;
2. enforces the torque invariant for the reported state (impaired_loco.safety.limit_targets, the hardware's
   alone: the sim's state is exact): |kp (q* - q) + kd (dq* - dq) + tau| within that limit for every true state
   within the report's plausible error (`position_error`, `velocity_error`, `state_age`: any velocity up to the
   reported speed plus the error, either way), on the values the transport's wire carries (`wire`, its
   quantization). Gains are scaled down rather than dq* moved towards the reported velocity, damping included.
   The state given here is plausible (impaired_loco.plausibility has refused the others before the supervisor
   sees them);
3. runs the SDK's PowerProtect (facts 1.6): P = sum |tauEst * dq| over the 12 motors against 100 W x factor,
   with its counter (up 1 per cycle over, down 1 per cycle under; trip above 5);
4. checks the trunk tilt (impaired_loco.attitude) against `tilt_limit_deg`.

Checks 3 and 4 report a trip; the supervisor turns a trip into damping that only an operator leaves.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets
from impaired_loco.safety import (
    POSITION_ERROR, STATE_AGE, VELOCITY_ERROR, Limits, WireImage, caps_changed, gain_and_error_problems, limit_targets,
    static_caps,
)

from go1_hw_bridge.signals import RobotState

WATT_LIMIT: float = 1000.0  # SDK Safety::WattLimit; the limit is WATT_LIMIT * factor / 10
POWER_COUNT_MAX: int = 10  # SDK Wcount saturates here
POWER_COUNT_TRIP: int = 5  # and trips above this


@dataclass(frozen=True)
class SafetyConfig:
    clamp_positions: bool = True  # clamp q targets into SAFE_POSITION_LOWER/UPPER
    position_margin: float = 0.0  # rad kept clear of the SAFE limits
    torque_limit_scale: float = 1.0  # fraction of spec.TORQUE_LIMIT allowed, (0, 1]
    kp_max: float = spec.LOCK_KP  # N m/rad; LOCK_KP so that a locked-joint fault can be emulated
    kd_max: float = 10.0  # N m s/rad (twice DAMPING_KD)
    power_protect_factor: int = 9  # SDK PowerProtect factor 1..10 (limit 100 W x factor); 0 = off
    tilt_limit_deg: float = round(math.degrees(spec.FALL_TILT), 6)  # trunk tilt that trips; 0 = off
    # The plausible error of a reported state, that the torque bound holds for (impaired_loco.safety)
    position_error: float = POSITION_ERROR  # rad
    velocity_error: float = VELOCITY_ERROR  # rad/s
    state_age: float = STATE_AGE  # s

    def problems(self) -> list[str]:
        out = []
        lower, upper = self.position_bounds()
        if not (math.isfinite(self.position_margin) and self.position_margin >= 0.0 and np.all(lower < upper)):
            out.append(f"position_margin must be >= 0 and leave a range for every joint, got {self.position_margin}")
        if not (math.isfinite(self.torque_limit_scale) and 0.0 < self.torque_limit_scale <= 1.0):
            out.append(f"torque_limit_scale must be in (0, 1], got {self.torque_limit_scale}")
        if not 0 <= self.power_protect_factor <= 10:
            out.append(f"power_protect_factor must be 0 (off) or 1..10, got {self.power_protect_factor}")
        if not (math.isfinite(self.tilt_limit_deg) and 0.0 <= self.tilt_limit_deg <= 180.0):
            out.append(f"tilt_limit_deg must be in [0, 180] (0 = off), got {self.tilt_limit_deg}")
        return out + gain_and_error_problems(self)

    @property
    def limits(self) -> Limits:
        return Limits.of(self.torque_limit_scale, self.position_margin, self.kp_max, self.kd_max, self.position_error,
                         self.velocity_error, self.state_age)

    def position_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return spec.SAFE_POSITION_LOWER + self.position_margin, spec.SAFE_POSITION_UPPER - self.position_margin

    @property
    def torque_limit(self) -> np.ndarray:
        return spec.TORQUE_LIMIT * self.torque_limit_scale

    @property
    def power_limit(self) -> float:
        """W; inf when power protection is off."""
        return WATT_LIMIT * self.power_protect_factor / 10.0 if self.power_protect_factor else math.inf


@dataclass(frozen=True)
class Trip:
    """A check that failed: `kind` names its counter, `message` says what was measured."""

    kind: str
    message: str


@dataclass(frozen=True)
class SafetyResult:
    targets: JointTargets  # what may be sent
    trip: Trip | None  # why the robot must go to damping, or None
    power: float  # W, sum |tauEst dq| this cycle (nan without a state)


class SafetyLayer:
    """Stateful only for PowerProtect's counter. `counters` counts the cycles each limit acted in; trips are
    counted by the supervisor, once per trip."""

    def __init__(self, config: SafetyConfig, wire: WireImage | None = None) -> None:
        """`wire`: what the transport's encoding makes of a command (None = exact), so that the torque bound
        holds for what the motor decodes, not only for the floats handed to the transport."""
        problems = config.problems()
        if problems:
            raise ValueError("; ".join(problems))
        self.config = config
        self._limits = config.limits
        self._wire = wire
        self._power_limit = config.power_limit
        self._tilt_limit = math.radians(config.tilt_limit_deg) if config.tilt_limit_deg > 0.0 else math.inf
        self.power_count = 0
        self.counters: Counter[str] = Counter()

    def filter(self, targets: JointTargets, state: RobotState | None) -> SafetyResult:
        """Limit `targets` for the measured, plausible `state` (None before the first one: the static caps),
        and run the trip checks on that state."""
        out = self.limit(targets, state)
        if state is None:
            return SafetyResult(out, None, math.nan)
        power = float(np.sum(np.abs(state.tau_est * state.dq)))
        return SafetyResult(out, self._power_protect(power) or self._tilt(state), power)

    def limit(self, targets: JointTargets, state: RobotState | None) -> JointTargets:
        """The torque invariant alone (no trip checks, no PowerProtect counting)."""
        capped = static_caps(targets, self._limits)
        changed = caps_changed(targets, capped)
        self._count("gain_clamped", changed["gains"])
        self._count("position_clamped", changed["position"])
        self._count("velocity_clamped", changed["velocity"])
        if state is None:
            return capped
        out = limit_targets(capped, self._limits, state.q, state.dq, self._wire, capped=True)
        self._count("torque_limited", out is not capped)
        return out

    def _power_protect(self, power: float) -> Trip | None:
        # SDK Safety::PowerProtect, step by step (facts 1.6).
        if not math.isfinite(self._power_limit):
            return None
        fail = False
        if power > self._power_limit:
            if self.power_count == POWER_COUNT_MAX:
                fail = True
            else:
                self.power_count += 1
        elif self.power_count > 0:
            self.power_count -= 1
        if fail or self.power_count > POWER_COUNT_TRIP:
            return Trip("power_protect", f"power protection: {power:.0f} W over the {self._power_limit:.0f} W limit")
        return None

    def _tilt(self, state: RobotState) -> Trip | None:
        tilt = state.tilt()
        if tilt is not None and tilt > self._tilt_limit:
            limit = self.config.tilt_limit_deg
            return Trip("tilt", f"tilt {math.degrees(tilt):.0f} deg over the {limit:.0f} deg limit")
        return None

    def _count(self, counter: str, acted: bool) -> None:
        if acted:
            self.counters[counter] += 1
