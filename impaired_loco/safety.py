"""The torque invariant the hardware bridge enforces on what it sends, and the static caps both bridges apply. No ROS.

Whatever arrives, `limit_targets` returns a command that satisfies, per joint:

* no NaN or inf anywhere; 0 <= kp <= kp_max, 0 <= kd <= kd_max; |dq*| <= VELOCITY_LIMIT;
* q* inside [position_lower, position_upper] (the clamp is the last thing applied);
* what the velocity target adds on its own is bounded: |kd dq*| <= torque_limit (a static cap: no state needed);
* with a reported state (q_r, dq_r): for EVERY true state (q, dq) of the joint within the plausible error of the
  report,

      |q - q_r| <= e_q = position_error + v * state_age,   |dq| <= v = |dq_r| + velocity_error,

  |kp (q* - q) + kd (dq* - dq) + tau| <= torque_limit, evaluated on the values the wire will actually carry
  (`wire`: the transport's quantization). The true velocity may be anything up to the reported speed plus the
  error, either way: a robot that reports 25 rad/s while its joints stand still, or the wrong sign, is covered;
  the position error is what the joint may move while the state ages (one packet, and the motor's delay).

The left side is affine in (q, dq), so its largest value over that box is exactly
W = |kp (q* - q_r) + kd dq* + tau| + kp e_q + kd v: the bound is W <= torque_limit. A bound that only held for the
reported velocity (dq* moved towards dq_r so that kd (dq* - dq_r) fits) turned a wrong velocity into a push.

The torque is brought under the limit in steps that keep as much of the request as possible and never add a push
of their own: first the feed-forward pushing the same way as the excess is taken back, then the position error
(q* moves towards the reported joint, clipped into the range), then the velocity target (dq* towards 0, never
towards the reported velocity), and what is left (the margin the state's error needs, anchors outside the range,
the wire's rounding) is taken by scaling the joint's kp, kd and tau down together; a joint that even that cannot
bring under the limit gets no torque at all (kp = kd = tau = 0). Without a state only the static caps apply; a
caller with an implausible state (impaired_loco.plausibility) sends damping instead, which this bounds too.
The sim bridge applies `static_caps` only: MuJoCo's state is exact and its actuators saturate at TORQUE_LIMIT.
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
# The plausible error of a Go1's reported joint state. Position: the encoder sits on the rotor, before the
# gearbox's backlash (~0.01 rad at the joint). Velocity: the motor's differentiated encoder is noisy at a few
# tenths of a rad/s, and the joint changes speed while the state ages (issue 25 measured 0.8 rad/s within one
# packet under a full-torque push). Age: one 2 ms LowState period plus the board's and the motor's delay.
POSITION_ERROR: float = 0.01  # rad
VELOCITY_ERROR: float = 1.0  # rad/s
STATE_AGE: float = 2.0 * spec.LOWLEVEL_DT  # s


@dataclass(frozen=True)
class Limits:
    """Per-joint caps, (12,) arrays in robot order."""

    position_lower: np.ndarray  # rad
    position_upper: np.ndarray  # rad
    torque_limit: np.ndarray  # N m
    kp_max: float  # N m/rad
    kd_max: float  # N m s/rad
    # The plausible error of a reported state (module docstring), the defaults a Go1's:
    position_error: float = POSITION_ERROR  # rad
    velocity_error: float = VELOCITY_ERROR  # rad/s
    state_age: float = STATE_AGE  # s

    @classmethod
    def of(cls, torque_limit_scale: float = 1.0, position_margin: float = 0.0, kp_max: float = spec.LOCK_KP,
           kd_max: float = 10.0, position_error: float = POSITION_ERROR, velocity_error: float = VELOCITY_ERROR,
           state_age: float = STATE_AGE) -> Limits:
        """robot_spec's SAFE position range shrunk by `position_margin`, TORQUE_LIMIT x `torque_limit_scale`."""
        return cls(spec.SAFE_POSITION_LOWER + position_margin, spec.SAFE_POSITION_UPPER - position_margin,
                   spec.TORQUE_LIMIT * torque_limit_scale, float(kp_max), float(kd_max), float(position_error),
                   float(velocity_error), float(state_age))

    def state_error(self, dq_meas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(e_q, v) of the module docstring for the reported velocities `dq_meas`: the largest |q - q_r| and |dq|
        a true state may have."""
        speed = np.abs(dq_meas) + self.velocity_error
        return self.position_error + speed * self.state_age, speed

    def problems(self) -> list[str]:
        out = []
        if not np.all(self.position_lower < self.position_upper):
            out.append("the position range is empty for some joint")
        if not (np.all(np.isfinite(self.torque_limit)) and np.all(self.torque_limit > 0.0)):
            out.append("torque limits must be positive")
        return out + gain_and_error_problems(self)


def gain_and_error_problems(config: object) -> list[str]:
    """What is wrong with `config`'s kp_max, kd_max (> 0) and plausible state error (position_error,
    velocity_error, state_age: >= 0), by those attribute names: Limits' rules, which a config that holds the same
    fields (the hardware bridge's SafetyConfig) checks with too."""
    out = []
    for name in ("kp_max", "kd_max"):
        value = getattr(config, name)
        if not (math.isfinite(value) and value > 0.0):
            out.append(f"{name} must be > 0, got {value}")
    for name in ("position_error", "velocity_error", "state_age"):
        value = getattr(config, name)
        if not (math.isfinite(value) and value >= 0.0):
            out.append(f"{name} must be >= 0, got {value}")
    return out


def worst_torque(t: JointTargets, q_meas: np.ndarray, error_q: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """max |kp (q* - q) + kd (dq* - dq) + tau| over |q - q_meas| <= error_q, |dq| <= speed (exact: the torque is
    affine in q and dq, its largest |value| lies on a corner of that box)."""
    return np.abs(t.kp * (t.q - q_meas) + t.kd * t.dq + t.tau) + t.kp * error_q + t.kd * speed


def _clip(x: np.ndarray, lo, hi) -> np.ndarray:
    return np.minimum(np.maximum(x, lo), hi)  # np.clip costs several times more on 12 values (500 Hz loop)


def static_caps(t: JointTargets, limits: Limits) -> JointTargets:
    """The caps that need no state, |kd dq*| <= torque_limit among them. Non-finite entries become the safe value
    (0, or the range's middle for q*): callers refuse such commands before, this only keeps the invariant
    unconditional."""
    q, dq, kp, kd, tau = t.q, t.dq, t.kp, t.kd, t.tau
    if not math.isfinite(float(q.sum() + dq.sum() + kp.sum() + kd.sum() + tau.sum())):  # NaN, inf or overflow
        q = np.where(np.isfinite(q), q, 0.5 * (limits.position_lower + limits.position_upper))
        dq, kp, kd, tau = (np.nan_to_num(v, nan=0.0) for v in (dq, kp, kd, tau))
    kd = _clip(kd, 0.0, limits.kd_max)
    # AIM: the product of the two rounded floats must not land above the limit
    dq_max = np.minimum(spec.VELOCITY_LIMIT, AIM * limits.torque_limit / np.maximum(kd, 1e-300))
    return JointTargets(_clip(q, limits.position_lower, limits.position_upper), _clip(dq, -dq_max, dq_max),
                        _clip(kp, 0.0, limits.kp_max), kd, _clip(tau, -limits.torque_limit, limits.torque_limit))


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
    """`t` made to satisfy the invariant of the module docstring. `q_meas`, `dq_meas`: a plausible reported state
    (finite, near the range), or None for the static caps only. `wire`: the transport's rounding (None = exact).
    `capped`: `t` is already `static_caps(t, limits)` (saves the 500 Hz loop doing it twice)."""
    if not capped:
        t = static_caps(t, limits)
    if q_meas is None or dq_meas is None:
        return t
    image = wire or (lambda x: x)
    lo, hi, limit = limits.position_lower, limits.position_upper, limits.torque_limit
    error_q, speed = limits.state_error(dq_meas)
    q, dq, kp, kd, tau = t.q, t.dq, t.kp, t.kd, t.tau
    push = kp * (q - q_meas) + kd * dq + tau  # what the command asks of a joint standing still at q_meas
    margin = kp * error_q + kd * speed  # what the state's error may add to it
    excess = np.abs(push) + margin - AIM * limit
    if not np.any(excess > 0.0):  # the common case: only the wire's rounding is left to check
        if not np.any(_need(image(t), q_meas, error_q, speed) > limit):
            return t
    else:
        # The steps take back at most the push itself (never reverse it): past that, only scaling helps.
        excess, sign = np.minimum(excess, np.abs(push)), np.sign(push)
        back = np.where(excess > 0.0, np.minimum(excess, np.maximum(sign * tau, 0.0)), 0.0)
        tau, excess = tau - sign * back, excess - back
        # Position error: q* towards the reported joint, but never outside the range.
        stiff = kp > 0.0
        pull = np.maximum(sign * kp * (q - _clip(q_meas, lo, hi)), 0.0)
        back = np.where((excess > 0.0) & stiff, np.minimum(excess, pull), 0.0)
        q, excess = q - sign * back / np.where(stiff, kp, 1.0), excess - back
        # Velocity target: dq* towards 0. Never towards the reported velocity: if that is wrong, it is a push.
        damped = kd > 0.0
        pull = np.maximum(sign * kd * dq, 0.0)
        back = np.where((excess > 0.0) & damped, np.minimum(excess, pull), 0.0)
        dq = dq - sign * back / np.where(damped, kd, 1.0)
    out = JointTargets(_clip(q, lo, hi), dq, kp, kd, tau)
    # What is left (the margin the state's error needs, anchors outside the range, the wire's rounding) scales the
    # joint's whole law down, on the values the motor will decode: W is linear in (kp, kd, tau).
    for _ in range(SCALE_TRIES):
        need = _need(image(out), q_meas, error_q, speed)
        over = need > limit
        if not over.any():
            return out
        s = np.where(over, SCALE_MARGIN * limit / np.where(over, need, 1.0), 1.0)
        out = JointTargets(out.q, out.dq, out.kp * s, out.kd * s, out.tau * s)
    over = _need(image(out), q_meas, error_q, speed) > limit
    return JointTargets(out.q, out.dq, np.where(over, 0.0, out.kp), np.where(over, 0.0, out.kd),
                        np.where(over, 0.0, out.tau))


def _need(seen: JointTargets, q_meas: np.ndarray, error_q: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """The larger of the two bounded quantities, the worst-case torque and |kd dq*|, as decoded."""
    return np.maximum(worst_torque(seen, q_meas, error_q, speed), np.abs(seen.kd * seen.dq))
