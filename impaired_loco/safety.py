"""The torque invariant every bridge enforces on what it sends to the motors. No ROS.

Whatever arrives, `limit_targets` returns a command that satisfies, per joint:

* no NaN or inf anywhere; 0 <= kp <= kp_max, 0 <= kd <= kd_max; |dq*| <= VELOCITY_LIMIT;
* q* inside [position_lower, position_upper] (the clamp is the last thing applied);
* with a measured state (q, dq): |kp (q* - q) + kd (dq* - dq) + tau| <= torque_limit, the velocity term included,
  evaluated on the values the wire will actually carry (`wire`: the transport's quantization).

The torque is brought under the limit in steps that keep as much of the request as possible and never add a push
of their own: first the feed-forward pushing the same way as the excess is taken back, then the position error
(q* moves towards the measured joint, clipped into the range), then the velocity error (dq* towards dq), and if
the wire's rounding still leaves an excess, the joint's gains and feed-forward are scaled down; a joint that even
that cannot bring under the limit gets no torque at all (kp = kd = tau = 0). Without a state only the static caps
apply; a caller with an implausible state (impaired_loco.plausibility) sends damping instead.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets

WireImage = Callable[[JointTargets], JointTargets]  # what the motor decodes from what a transport would send
SCALE_TRIES: int = 3  # gain scalings tried against the wire's rounding before a joint is made torque-free
SCALE_MARGIN: float = 0.999  # scale a little further than the exact ratio, so rounding lands under the limit
AIM: float = 1.0 - 1e-9  # the steps aim this fraction of the limit: float rounding must not land above it


@dataclass(frozen=True)
class Limits:
    """Per-joint caps, (12,) arrays in robot order."""

    position_lower: np.ndarray  # rad
    position_upper: np.ndarray  # rad
    torque_limit: np.ndarray  # N m
    kp_max: float  # N m/rad
    kd_max: float  # N m s/rad

    @classmethod
    def of(cls, torque_limit_scale: float = 1.0, position_margin: float = 0.0, kp_max: float = spec.LOCK_KP,
           kd_max: float = 10.0) -> Limits:
        """robot_spec's SAFE position range shrunk by `position_margin`, TORQUE_LIMIT x `torque_limit_scale`."""
        return cls(spec.SAFE_POSITION_LOWER + position_margin, spec.SAFE_POSITION_UPPER - position_margin,
                   spec.TORQUE_LIMIT * torque_limit_scale, float(kp_max), float(kd_max))

    def problems(self) -> list[str]:
        out = []
        if not np.all(self.position_lower < self.position_upper):
            out.append("the position range is empty for some joint")
        if not (np.all(np.isfinite(self.torque_limit)) and np.all(self.torque_limit > 0.0)):
            out.append("torque limits must be positive")
        for name in ("kp_max", "kd_max"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                out.append(f"{name} must be > 0, got {value}")
        return out


def motor_torque(t: JointTargets, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """What a motor running the PD law computes from the measured q, dq (before its own saturation)."""
    return t.kp * (t.q - q) + t.kd * (t.dq - dq) + t.tau


def _clip(x: np.ndarray, lo, hi) -> np.ndarray:
    return np.minimum(np.maximum(x, lo), hi)  # np.clip costs several times more on 12 values (500 Hz loop)


def static_caps(t: JointTargets, limits: Limits) -> JointTargets:
    """The caps that need no state. Non-finite entries become the safe value (0, or the range's middle for q*):
    callers refuse such commands before, this only keeps the invariant unconditional."""
    q, dq, kp, kd, tau = t.q, t.dq, t.kp, t.kd, t.tau
    if not math.isfinite(float(q.sum() + dq.sum() + kp.sum() + kd.sum() + tau.sum())):  # NaN, inf or overflow
        q = np.where(np.isfinite(q), q, 0.5 * (limits.position_lower + limits.position_upper))
        dq, kp, kd, tau = (np.nan_to_num(v, nan=0.0) for v in (dq, kp, kd, tau))
    return JointTargets(_clip(q, limits.position_lower, limits.position_upper),
                        _clip(dq, -spec.VELOCITY_LIMIT, spec.VELOCITY_LIMIT), _clip(kp, 0.0, limits.kp_max),
                        _clip(kd, 0.0, limits.kd_max), _clip(tau, -limits.torque_limit, limits.torque_limit))


def caps_changed(t: JointTargets, capped: JointTargets) -> dict[str, bool]:
    """Which of `static_caps` changed what the motors do, by kind: "gains", "position", "velocity", "torque".

    A position target under kp = 0, or a velocity target under kd = 0, acts on nothing: damping and passive
    commands fill q with zeros or the measured pose (a lying robot's is outside the position caps), and counting
    those made every damping command look capped."""
    pulled, damped = capped.kp > 0.0, capped.kd > 0.0
    return {
        "gains": not (np.array_equal(capped.kp, t.kp) and np.array_equal(capped.kd, t.kd)),
        "position": not np.array_equal(capped.q[pulled], t.q[pulled]),
        "velocity": not np.array_equal(capped.dq[damped], t.dq[damped]),
        "torque": not np.array_equal(capped.tau, t.tau),
    }


def limit_targets(t: JointTargets, limits: Limits, q_meas: np.ndarray | None = None,
                  dq_meas: np.ndarray | None = None, wire: WireImage | None = None, capped: bool = False) -> JointTargets:
    """`t` made to satisfy the invariant of the module docstring. `q_meas`, `dq_meas`: a plausible measured state
    (finite, near the range), or None for the static caps only. `wire`: the transport's rounding (None = exact).
    `capped`: `t` is already `static_caps(t, limits)` (saves the 500 Hz loop doing it twice)."""
    if not capped:
        t = static_caps(t, limits)
    if q_meas is None or dq_meas is None:
        return t
    image = wire or (lambda x: x)
    lo, hi, limit = limits.position_lower, limits.position_upper, limits.torque_limit
    q, dq, kp, kd, tau = t.q, t.dq, t.kp, t.kd, t.tau
    total = kp * (q - q_meas) + kd * (dq - dq_meas) + tau
    if not np.any(np.abs(total) > AIM * limit):  # the common case: only the wire's rounding is left to check
        seen = image(t)
        if not np.any(np.abs(motor_torque(seen, q_meas, dq_meas)) > limit):
            return t
    excess = np.abs(total) - AIM * limit
    if np.any(excess > 0.0):
        sign = np.sign(total)
        back = np.where(excess > 0.0, np.minimum(excess, np.maximum(sign * tau, 0.0)), 0.0)
        tau, excess = tau - sign * back, excess - back
        # Position error: q* towards the measured joint, but never outside the range.
        stiff = kp > 0.0
        anchor = _clip(q_meas, lo, hi)
        push = np.maximum(sign * kp * (q - anchor), 0.0)
        back = np.where((excess > 0.0) & stiff, np.minimum(excess, push), 0.0)
        q, excess = q - sign * back / np.where(stiff, kp, 1.0), excess - back
        # Velocity error: dq* towards the measured velocity (inside the velocity limit).
        damped = kd > 0.0
        v_anchor = _clip(dq_meas, -spec.VELOCITY_LIMIT, spec.VELOCITY_LIMIT)
        push = np.maximum(sign * kd * (dq - v_anchor), 0.0)
        back = np.where((excess > 0.0) & damped, np.minimum(excess, push), 0.0)
        dq = dq - sign * back / np.where(damped, kd, 1.0)
    out = JointTargets(_clip(q, lo, hi), _clip(dq, -spec.VELOCITY_LIMIT, spec.VELOCITY_LIMIT), kp, kd, tau)
    # What is left over comes from anchors outside the range (a joint beyond its limit) and the wire's rounding:
    # scale the joint's whole law down, on the values the motor will decode.
    for _ in range(SCALE_TRIES):
        seen = image(out)
        torque = np.abs(motor_torque(seen, q_meas, dq_meas))
        over = torque > limit
        if not over.any():
            return out
        s = np.where(over, SCALE_MARGIN * limit / np.where(over, torque, 1.0), 1.0)
        out = JointTargets(out.q, out.dq, out.kp * s, out.kd * s, out.tau * s)
    seen = image(out)
    over = np.abs(motor_torque(seen, q_meas, dq_meas)) > limit
    return JointTargets(out.q, out.dq, np.where(over, 0.0, out.kp), np.where(over, 0.0, out.kd),
                        np.where(over, 0.0, out.tau))
