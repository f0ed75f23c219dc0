"""Joint faults: the table of faults in force, and what a fault does at the actuator.

Two fault modes, with the numbers of impaired_loco_interfaces/FaultState:

* zero torque: the motor outputs nothing, kp = kd = tau = 0 (no torque and no active damping either: the
  joint swings freely under gravity and contact forces);
* locked: the joint is jammed at a lock angle, modelled as a stiff hold q* = lock, dq* = 0,
  kp = LOCK_KP, kd = LOCK_KD, tau = 0, with the torque limit raised to LOCK_TORQUE_LIMIT because a jammed
  gearbox holds far more than the motor can push.

`apply_faults` is the one implementation of these semantics; the sim bridge applies it to every physics step
and training to its PD targets, so that both see the same broken joint. `FaultTable` is what the fault
manager keeps: it validates requests so that a bad request changes nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from impaired_loco import robot_spec as spec


class FaultMode(IntEnum):
    """Fault mode of one joint; same numbers as the FaultState message constants."""

    NORMAL = 0
    ZERO_TORQUE = 1
    LOCKED = 2


# Request words (InjectFault.mode) and the mode each one sets.
REQUEST_MODES: dict[str, FaultMode] = {
    "zero_torque": FaultMode.ZERO_TORQUE,
    "locked": FaultMode.LOCKED,
    "clear": FaultMode.NORMAL,
}
ALL_JOINTS: str = "all"  # joint word that, with mode "clear", clears every joint


@dataclass(frozen=True)
class FaultSnapshot:
    """The faults in force, one entry per joint in robot order (copies; safe to keep)."""

    mode: np.ndarray  # (12,) uint8, FaultMode values
    lock_position: np.ndarray  # (12,) rad; NaN where the joint is not locked
    onset: np.ndarray  # (12,) s, the `now` of the request; 0 where NORMAL
    duration: np.ndarray  # (12,) s; 0 = until cleared


def describe_faults(mode: np.ndarray, lock_position: np.ndarray) -> str:
    """Human-readable list of the faults in force, e.g. 'FL_calf locked at -1.500 rad', or 'none'."""
    parts = []
    for idx, m in enumerate(mode):
        if m == FaultMode.ZERO_TORQUE:
            parts.append(f"{spec.JOINT_SHORT_NAMES[idx]} zero_torque")
        elif m == FaultMode.LOCKED:
            parts.append(f"{spec.JOINT_SHORT_NAMES[idx]} locked at {lock_position[idx]:.3f} rad")
    return ", ".join(parts) if parts else "none"


def validate_fault_arrays(mode: np.ndarray, lock_position: np.ndarray) -> str | None:
    """Check fault arrays received from elsewhere (a FaultState message); None when valid, else why not."""
    mode = np.asarray(mode)
    lock_position = np.asarray(lock_position, dtype=np.float64)
    if mode.shape != (spec.NUM_JOINTS,) or lock_position.shape != (spec.NUM_JOINTS,):
        return f"fault arrays must have {spec.NUM_JOINTS} entries, got {mode.shape} and {lock_position.shape}"
    valid = [int(m) for m in FaultMode]
    bad = [i for i, m in enumerate(mode) if int(m) not in valid]
    if bad:
        return f"unknown fault mode {int(mode[bad[0]])} on {spec.JOINT_SHORT_NAMES[bad[0]]}; valid: {valid}"
    locked = mode == FaultMode.LOCKED
    outside = locked & ~(
        (lock_position >= spec.POSITION_LOWER) & (lock_position <= spec.POSITION_UPPER)
    )  # also catches NaN
    if outside.any():
        idx = int(np.flatnonzero(outside)[0])
        return (
            f"lock position {lock_position[idx]} rad of {spec.JOINT_SHORT_NAMES[idx]} is outside "
            f"[{spec.POSITION_LOWER[idx]}, {spec.POSITION_UPPER[idx]}] rad"
        )
    return None


class FaultTable:
    """The faults in force on the 12 joints; requests are validated as a whole and rejected ones change nothing."""

    def __init__(self) -> None:
        n = spec.NUM_JOINTS
        self._mode = np.full(n, FaultMode.NORMAL, dtype=np.uint8)
        self._lock = np.full(n, np.nan)
        self._onset = np.zeros(n)
        self._duration = np.zeros(n)

    def apply(
        self,
        joint: str,
        mode: str,
        lock_position: float,
        duration: float,
        now: float,
        q_meas: np.ndarray | None,
    ) -> tuple[bool, str]:
        """Apply one InjectFault request.

        Args:
            joint: short or full joint name (any case), a motor index, or "all" (only with mode "clear").
            mode: "zero_torque", "locked" or "clear".
            lock_position: lock angle (rad) for "locked"; NaN = hold the joint at its measured angle q_meas.
            duration: seconds the fault lasts from now; 0 = until cleared.
            now: current time (s); becomes the fault's onset.
            q_meas: measured joint positions (12,), robot order, or None when none has been received.

        Returns:
            (ok, message): whether the request was applied, and what happened or why it was rejected.
        """
        mode_key = mode.strip().lower()
        if mode_key not in REQUEST_MODES:
            return False, f"unknown mode '{mode}'; valid modes: {', '.join(REQUEST_MODES)}"
        new_mode = REQUEST_MODES[mode_key]
        if not (math.isfinite(duration) and duration >= 0.0):
            return False, f"duration must be finite and >= 0 s (0 = until cleared), got {duration}"

        if joint.strip().lower() == ALL_JOINTS:
            if new_mode != FaultMode.NORMAL:
                return False, (
                    f"joint '{ALL_JOINTS}' is only valid with mode 'clear'; "
                    f"valid joints: {', '.join(spec.JOINT_SHORT_NAMES)}"
                )
            had = describe_faults(self._mode, self._lock)
            self._clear(np.arange(spec.NUM_JOINTS))
            return True, f"cleared all faults (were: {had})"
        try:
            jid = spec.resolve_joint(joint)
        except ValueError as err:
            return False, str(err)
        idx = jid.index

        if new_mode == FaultMode.NORMAL:
            was_normal = self._mode[idx] == FaultMode.NORMAL
            self._clear(np.array([idx]))
            return True, f"{jid.short_name} was already normal" if was_normal else f"cleared {jid.short_name}"

        lock = math.nan
        if new_mode == FaultMode.LOCKED:
            ok, lock_or_msg = self._lock_angle(idx, lock_position, q_meas)
            if not ok:
                return False, lock_or_msg
            lock = lock_or_msg
        self._mode[idx] = new_mode
        self._lock[idx] = lock
        self._onset[idx] = now
        self._duration[idx] = duration
        until = f"for {duration:g} s" if duration > 0.0 else "until cleared"
        what = f"locked at {lock:.3f} rad" if new_mode == FaultMode.LOCKED else "zero_torque"
        return True, f"{jid.short_name} {what} {until}"

    @staticmethod
    def _lock_angle(idx: int, lock_position: float, q_meas: np.ndarray | None) -> tuple[bool, float | str]:
        name = spec.JOINT_SHORT_NAMES[idx]
        lower, upper = float(spec.POSITION_LOWER[idx]), float(spec.POSITION_UPPER[idx])
        if math.isnan(lock_position):
            if q_meas is None or not np.isfinite(q_meas[idx]):
                return False, (
                    f"lock_position NaN means 'hold {name} where it is', but no joint state has been received; "
                    "give an explicit lock_position"
                )
            # The measured angle may sit a hair outside the range (soft joint limits); a hold target beyond
            # the limit would press the joint into its stop, so hold at the nearest angle inside it.
            return True, float(np.clip(q_meas[idx], lower, upper))
        if not lower <= lock_position <= upper:
            return False, f"lock_position {lock_position} rad is outside {name}'s range [{lower}, {upper}] rad"
        return True, float(lock_position)

    def _clear(self, idx: np.ndarray) -> None:
        self._mode[idx] = FaultMode.NORMAL
        self._lock[idx] = np.nan
        self._onset[idx] = 0.0
        self._duration[idx] = 0.0

    def expire(self, now: float) -> list[str]:
        """Clear the timed faults whose duration has run out by `now`; returns the short names cleared."""
        timed = (self._mode != FaultMode.NORMAL) & (self._duration > 0.0)
        done = np.flatnonzero(timed & (now >= self._onset + self._duration))
        self._clear(done)
        return [spec.JOINT_SHORT_NAMES[i] for i in done]

    def snapshot(self) -> FaultSnapshot:
        """Copies of the fault arrays."""
        return FaultSnapshot(self._mode.copy(), self._lock.copy(), self._onset.copy(), self._duration.copy())

    def describe(self) -> str:
        """Human-readable list of the faults in force."""
        return describe_faults(self._mode, self._lock)


def remove_torque(
    kp: np.ndarray, kd: np.ndarray, tau: np.ndarray, modes: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The zero-torque fault alone: kp = kd = tau = 0 on ZERO_TORQUE joints (new arrays). `apply_faults` and the
    hardware bridge's damping (where a locked joint is not emulated: that would be a stiff hold) share it."""
    zero = np.asarray(modes) == FaultMode.ZERO_TORQUE
    return np.where(zero, 0.0, kp), np.where(zero, 0.0, kd), np.where(zero, 0.0, tau)


def apply_faults(
    q: np.ndarray,
    dq: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    tau: np.ndarray,
    modes: np.ndarray,
    lock_positions: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What the motor board of a faulty joint actually runs, given the commanded PD targets.

    Args:
        q, dq, kp, kd, tau: commanded targets and gains, (..., 12) (one robot or a batch), robot order.
        modes: FaultMode per joint, broadcastable to the commands. lock_positions: lock angles (rad), same shape
            as modes; only read where the joint is LOCKED.

    Returns:
        (q, dq, kp, kd, tau, torque_limit): new arrays (inputs are not modified) to feed to `pd_torque`;
        torque_limit is TORQUE_LIMIT, with LOCK_TORQUE_LIMIT on locked joints.
    """
    modes = np.asarray(modes)
    locked = modes == FaultMode.LOCKED
    q_out = np.where(locked, lock_positions, q)
    dq_out = np.where(locked, 0.0, dq)
    kp_out, kd_out, tau_out = remove_torque(
        np.where(locked, spec.LOCK_KP, kp), np.where(locked, spec.LOCK_KD, kd), np.where(locked, 0.0, tau), modes
    )
    torque_limit = np.where(locked, spec.LOCK_TORQUE_LIMIT, spec.TORQUE_LIMIT)
    return q_out, dq_out, kp_out, kd_out, tau_out, torque_limit


def fault_expiry(duration: np.ndarray, elapsed: np.ndarray, now: float) -> np.ndarray:
    """When each fault of a FaultState ends, on the receiver's clock: `now` + what is left of its duration.

    A bridge expires timed faults itself with this, so a fault stops when its duration is up even if the fault
    manager that set it has died. `duration` (s, 0 = until cleared) and `elapsed` (s since the fault's onset, on
    the publisher's clock) are the message's, per joint; inf where the fault has no end.

    Raises:
        ValueError: when the arrays do not have one entry per joint or hold a non-finite or negative duration.
    """
    duration, elapsed = np.asarray(duration, dtype=np.float64), np.asarray(elapsed, dtype=np.float64)
    if duration.shape != (spec.NUM_JOINTS,) or elapsed.shape != (spec.NUM_JOINTS,):
        raise ValueError(f"fault durations and onsets must have {spec.NUM_JOINTS} entries")
    if not (np.all(np.isfinite(duration)) and np.all(duration >= 0.0)):
        raise ValueError(f"fault durations must be finite and >= 0 (0 = until cleared), got {duration.tolist()}")
    if not np.all(np.isfinite(elapsed)):
        raise ValueError("fault onsets must be finite times")
    return np.where(duration > 0.0, now + duration - elapsed, math.inf)


def faults_in_force(
    mode: np.ndarray, lock_position: np.ndarray, expiry: np.ndarray, now: float
) -> tuple[np.ndarray, np.ndarray]:
    """(mode, lock_position) with every fault whose `expiry` (fault_expiry) has passed by `now` cleared."""
    over = np.asarray(expiry) <= now
    mode = np.where(over, FaultMode.NORMAL, mode).astype(np.uint8)
    return mode, np.where(over, np.nan, lock_position)
