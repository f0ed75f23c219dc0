"""Is a reported robot state one a Go1 can be in? One checker for every transport and emulator test. No ROS.

A state that fails is not published and not used to shape torques; the cause is counted. What follows depends on
the cause (`Finding.damp`):

* joint values (non-finite, position outside the joint's range plus a margin, velocity beyond the motor's limit,
  a jump between two states that the velocity limit cannot explain), a motor's error mode or an over-temperature:
  damping at once. The PD law turns a wrong joint reading straight into torque, and a motor in error or too hot
  must not be driven; a real robot does not report such a state once by chance.
* the IMU (quaternion norm far from 1; gyroscope or accelerometer non-finite or beyond the full scale of any
  MEMS IMU) and foot force beyond a physical bound: the policy reads them (a NaN gyro is a NaN observation), the
  torque limit does not. One bad IMU or foot sample is dropped (not published, not used); `soft_limit` of them in
  a row damp.

The jump check compares with the last accepted state; `forget` drops it (after a loss of state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from impaired_loco import robot_spec as spec

HARD_CAUSES: tuple[str, ...] = (
    "non_finite", "position_range", "velocity_limit", "position_jump", "motor_error", "temperature",
)
SOFT_CAUSES: tuple[str, ...] = ("quaternion_norm", "gyroscope", "accelerometer", "foot_force")
CAUSES: tuple[str, ...] = HARD_CAUSES + SOFT_CAUSES


@dataclass(frozen=True)
class PlausibilityConfig:
    position_margin: float = 0.15  # rad beyond robot_spec POSITION_LOWER/UPPER (the URDF's mechanical range)
    velocity_factor: float = 1.5  # x robot_spec.VELOCITY_LIMIT: measured velocity overshoots the rating a little
    jump_slack: float = 0.05  # rad a joint may move beyond velocity limit x time between two states (encoder noise)
    # s added to the time between two states for the jump check: their stamps are when the bridge read them, and a
    # loaded computer reads packets that queued up late (the last of a burst wins); a state this much older is
    # counted lost anyway (the state timeout)
    jump_time_slack: float = 0.05
    quaternion_tolerance: float = 0.1  # | |quaternion| - 1 | allowed
    # Per axis, the full scale of a BMI088-class MEMS IMU (2000 deg/s, 24 g): no reading beyond it is a measurement.
    # A falling trunk turns at a few rad/s; a hard landing peaks near 5 g.
    gyro_max: float = 35.0  # rad/s
    acc_max: float = 240.0  # m/s^2
    foot_force_max: float = 1000.0  # N per foot: ~8x the robot's weight (a landing peaks near 3x)
    temperature_max: float = 85.0  # deg C: a motor hotter than this is not driven
    temperature_warn: float = 70.0  # deg C: /diagnostics warns
    soft_limit: int = 5  # consecutive states with a bad IMU or foot force before damping (10 ms at 500 Hz)

    def problems(self) -> list[str]:
        out = []
        for name in ("position_margin", "jump_slack", "jump_time_slack", "quaternion_tolerance"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0):
                out.append(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("velocity_factor", "foot_force_max", "gyro_max", "acc_max"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0):
                out.append(f"{name} must be > 0, got {getattr(self, name)}")
        if not (math.isfinite(self.temperature_max) and 0.0 < self.temperature_warn <= self.temperature_max):
            out.append(f"need 0 < temperature_warn <= temperature_max, got {self.temperature_warn}, "
                       f"{self.temperature_max}")
        if self.soft_limit < 1:
            out.append(f"soft_limit must be >= 1, got {self.soft_limit}")
        return out


@dataclass(frozen=True)
class Finding:
    """Why a state was refused; `damp`: the bridge must go to damping now."""

    cause: str  # one of CAUSES
    message: str
    damp: bool


def _first(bad: np.ndarray) -> int:
    return int(np.flatnonzero(bad)[0])


class StateGate:
    """Checks consecutive states of the 12 joints (robot order) and the sensors a transport has."""

    def __init__(self, config: PlausibilityConfig | None = None) -> None:
        self.config = config or PlausibilityConfig()
        problems = self.config.problems()
        if problems:
            raise ValueError("; ".join(problems))
        c = self.config
        self._lower = spec.POSITION_LOWER - c.position_margin
        self._upper = spec.POSITION_UPPER + c.position_margin
        self._vmax = spec.VELOCITY_LIMIT * c.velocity_factor
        self._last: tuple[float, np.ndarray] | None = None
        self._soft_in_a_row = 0
        self._run_message = ""

    def forget(self) -> None:
        self._last = None

    def check(self, stamp: float, q: np.ndarray, dq: np.ndarray, quaternion: np.ndarray | None = None,
              foot_force: np.ndarray | None = None, temperature: np.ndarray | None = None,
              motor_error: np.ndarray | None = None, tau_est: np.ndarray | None = None,
              gyro: np.ndarray | None = None, acc: np.ndarray | None = None) -> Finding | None:
        """None when the state is plausible (it becomes the reference for the next jump check), else why not.

        `motor_error`: per motor, 0 = fine, else the code the motor reports. `temperature` in deg C (NaN: unknown).
        """
        finding = self._hard(stamp, q, dq, temperature, motor_error, tau_est)
        if finding is None:
            soft = self._soft(quaternion, foot_force, gyro, acc)
            if soft is not None:
                self._soft_in_a_row += 1
                damp = self._soft_in_a_row >= self.config.soft_limit
                if self._soft_in_a_row == self.config.soft_limit:
                    self._run_message = f"{soft[1]} ({self._soft_in_a_row} in a row)"
                # The run's first damping line for all of it, not one line per state (the values may change)
                return Finding(soft[0], self._run_message if damp else soft[1], damp)
            self._soft_in_a_row = 0
            self._last = (stamp, np.array(q, dtype=np.float64))
        return finding

    def _plainly_fine(self, stamp, q, dq, temperature, motor_error, tau_est) -> bool:
        # One cheap pass for the common case (500 Hz); comparisons with NaN are False, so NaN fails it too.
        ok = bool(np.all((q >= self._lower) & (q <= self._upper) & (np.abs(dq) <= self._vmax)))
        if ok and tau_est is not None:
            ok = math.isfinite(float(tau_est.sum()))
        if ok and motor_error is not None:
            ok = not motor_error.any()
        if ok and temperature is not None:
            ok = not bool(np.any(temperature > self.config.temperature_max))
        if ok and self._last is not None:
            t0, q0 = self._last
            ok = bool(np.all(np.abs(q - q0) <= self._jump_allowed(stamp - t0)))
        return ok

    def _hard(self, stamp, q, dq, temperature, motor_error, tau_est) -> Finding | None:
        q, dq = np.asarray(q, dtype=np.float64), np.asarray(dq, dtype=np.float64)
        if self._plainly_fine(stamp, q, dq, temperature, motor_error, tau_est):
            return None
        names = spec.JOINT_SHORT_NAMES
        for label, value in (("q", q), ("dq", dq), ("tau_est", tau_est)):
            if value is not None and not np.all(np.isfinite(value)):
                i = _first(~np.isfinite(value))
                return Finding("non_finite", f"{names[i]} {label} is {value[i]}", True)
        if motor_error is not None and np.any(motor_error != 0):
            i = _first(np.asarray(motor_error) != 0)
            return Finding("motor_error", f"{names[i]} reports motor error {int(motor_error[i]):#04x}", True)
        if temperature is not None:
            hot = np.asarray(temperature, dtype=np.float64) > self.config.temperature_max  # NaN (unknown) passes
            if hot.any():
                i = _first(hot)
                return Finding("temperature", f"{names[i]} at {temperature[i]:.0f} C (limit "
                               f"{self.config.temperature_max:.0f} C)", True)
        outside = (q < self._lower) | (q > self._upper)
        if outside.any():
            i = _first(outside)
            return Finding("position_range", f"{names[i]} reported at {q[i]:.3g} rad, outside "
                           f"[{self._lower[i]:.2f}, {self._upper[i]:.2f}]", True)
        fast = np.abs(dq) > self._vmax
        if fast.any():
            i = _first(fast)
            return Finding("velocity_limit", f"{names[i]} reported at {dq[i]:.3g} rad/s, beyond "
                           f"{self._vmax[i]:.1f}", True)
        if self._last is not None:
            t0, q0 = self._last
            dt = stamp - t0
            jump = np.abs(q - q0) > self._jump_allowed(dt)
            if jump.any():
                i = _first(jump)
                return Finding("position_jump", f"{names[i]} jumped {q[i] - q0[i]:+.3f} rad in {dt * 1e3:.0f} ms",
                               True)
        return None

    def _jump_allowed(self, dt: float) -> np.ndarray:
        # The rated velocity, not the measurement's overshoot allowance: a joint cannot average more over dt.
        return spec.VELOCITY_LIMIT * (max(dt, 0.0) + self.config.jump_time_slack) + self.config.jump_slack

    def _soft(self, quaternion, foot_force, gyro, acc) -> tuple[str, str] | None:
        c = self.config
        if quaternion is not None:
            quaternion = np.asarray(quaternion, dtype=np.float64)
            norm = math.sqrt(float(quaternion @ quaternion))
            if not abs(norm - 1.0) <= c.quaternion_tolerance:
                return "quaternion_norm", f"IMU quaternion norm {norm:.3g}, not a rotation"
        for cause, value, bound, unit in (("gyroscope", gyro, c.gyro_max, "rad/s"), ("accelerometer", acc, c.acc_max,
                                                                                    "m/s^2")):
            if value is not None:
                bad = ~(np.abs(value) <= bound)  # NaN is bad too
                if bad.any():
                    i = _first(bad)
                    return cause, f"IMU {cause} {'xyz'[i]} reads {value[i]:.3g} {unit}, beyond {bound:g}"
        if foot_force is not None:
            foot_force = np.asarray(foot_force, dtype=np.float64)
            bad = ~(np.abs(foot_force) <= c.foot_force_max)
            if bad.any():  # NaN is bad too
                i = _first(bad)
                return "foot_force", f"{spec.FOOT_NAMES[i]} force {foot_force[i]:.0f} N beyond {c.foot_force_max:.0f} N"
        return None
