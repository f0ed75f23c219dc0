"""The safety layer in front of every transport: limits on what is sent, and checks that trip to damping. No ROS.

Every cycle, whatever the source of the targets (policy, stand-up ramp, damping), `SafetyLayer.filter`:

1. clamps position targets into robot_spec's SAFE_POSITION_LOWER/UPPER (minus a margin), velocity targets to
   VELOCITY_LIMIT, and kp/kd to their maxima;
2. limits torque per joint to TORQUE_LIMIT x `torque_limit_scale`: the feed-forward is clamped, the stiffness
   term kp (q* - q) is bounded by moving q* towards the measured q, and if the predicted total still exceeds
   the limit, the feed-forward and then the position error are scaled back (never beyond zero: the layer only
   takes away what was asked for, it never adds a push of its own). The damping term is left alone;
3. runs the SDK's PowerProtect (facts 1.6): P = sum |tauEst * dq| over the 12 motors against 100 W x factor,
   with its counter (up 1 per cycle over, down 1 per cycle under; trip above 5);
4. checks the trunk tilt against `tilt_limit`.

Checks 3 and 4 report a trip; the supervisor turns a trip into damping that only an operator leaves.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets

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

    def problems(self) -> list[str]:
        out = []
        lower, upper = self.position_bounds()
        if not (math.isfinite(self.position_margin) and self.position_margin >= 0.0 and np.all(lower < upper)):
            out.append(f"position_margin must be >= 0 and leave a range for every joint, got {self.position_margin}")
        if not (math.isfinite(self.torque_limit_scale) and 0.0 < self.torque_limit_scale <= 1.0):
            out.append(f"torque_limit_scale must be in (0, 1], got {self.torque_limit_scale}")
        for name in ("kp_max", "kd_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                out.append(f"{name} must be > 0, got {value}")
        if not 0 <= self.power_protect_factor <= 10:
            out.append(f"power_protect_factor must be 0 (off) or 1..10, got {self.power_protect_factor}")
        if not (math.isfinite(self.tilt_limit_deg) and 0.0 <= self.tilt_limit_deg <= 180.0):
            out.append(f"tilt_limit_deg must be in [0, 180] (0 = off), got {self.tilt_limit_deg}")
        return out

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

    def __init__(self, config: SafetyConfig) -> None:
        problems = config.problems()
        if problems:
            raise ValueError("; ".join(problems))
        self.config = config
        self._lower, self._upper = config.position_bounds()
        self._torque_limit = config.torque_limit
        self._power_limit = config.power_limit
        self._tilt_limit = math.radians(config.tilt_limit_deg) if config.tilt_limit_deg > 0.0 else math.inf
        self.power_count = 0
        self.counters: Counter[str] = Counter()

    def filter(self, targets: JointTargets, state: RobotState | None) -> SafetyResult:
        """Limit `targets` for the measured `state` (None before the first one: only the static clamps)."""
        c, limit = self.config, self._torque_limit
        q, dq, tau = targets.q, targets.dq, targets.tau
        kp = np.minimum(targets.kp, c.kp_max)
        kd = np.minimum(targets.kd, c.kd_max)
        self._count("gain_clamped", not (np.array_equal(kp, targets.kp) and np.array_equal(kd, targets.kd)))
        if c.clamp_positions:
            q = self._clip("position_clamped", q, self._lower, self._upper)
        dq = self._clip("velocity_clamped", dq, -spec.VELOCITY_LIMIT, spec.VELOCITY_LIMIT)
        q_static, tau_in = q, tau
        tau = np.clip(tau, -limit, limit)
        power = math.nan
        trip = None
        if state is not None:
            q, tau = self._limit_torque(q, dq, kp, kd, tau, state)
            power = float(np.sum(np.abs(state.tau_est * state.dq)))
            trip = self._power_protect(power) or self._tilt(state)
        self._count("torque_limited", not (np.array_equal(q, q_static) and np.array_equal(tau, tau_in)))
        return SafetyResult(JointTargets(q, dq, kp, kd, tau), trip, power)

    def _limit_torque(self, q, dq, kp, kd, tau, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        limit = self._torque_limit
        stiff = kp > 0.0
        band = np.where(stiff, limit / np.where(stiff, kp, 1.0), np.inf)
        q = np.where(stiff, np.clip(q, state.q - band, state.q + band), q)
        predicted = kp * (q - state.q) + kd * (dq - state.dq) + tau
        excess = np.abs(predicted) - limit
        over = excess > 0.0
        if not over.any():
            return q, tau
        sign = np.sign(predicted)
        # Take the feed-forward back first, but only the part pushing the same way as the excess.
        ff_back = np.where(over, np.minimum(excess, np.maximum(sign * tau, 0.0)), 0.0)
        tau = tau - sign * ff_back
        excess = excess - ff_back
        # Then the position error, again only up to removing it.
        stiff_push = np.maximum(sign * kp * (q - state.q), 0.0)
        pos_back = np.where(over & stiff, np.minimum(np.maximum(excess, 0.0), stiff_push), 0.0)
        q = q - sign * pos_back / np.where(stiff, kp, 1.0)
        return q, tau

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

    def _clip(self, counter: str, value: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        out = np.clip(value, lower, upper)
        self._count(counter, not np.array_equal(out, value))
        return out

    def _count(self, counter: str, acted: bool) -> None:
        if acted:
            self.counters[counter] += 1
