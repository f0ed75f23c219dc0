"""Transport `can`: 12 MIT-mode motor drivers on one or more CAN buses, through python-can.

Per joint: a bus (index into `channels`), a CAN id, a direction (+1/-1) and a zero offset, so that
    q_joint = direction * p_motor + zero_offset,  dq_joint = direction * v_motor,  tau_joint = direction * t_motor
(kp and kd are the same in both frames). Each cycle sends one command frame per motor and drains the replies;
a state is returned once every motor has answered, stamped with the oldest reply in it, so the robot-state
watchdog sees a motor that went quiet.

Bad input is counted per frame and the cycle goes on: error frames and read failures (`bus_errors`), replies
of a length no firmware sends (`bad_length`), frames from ids no joint has (`unknown_id`). A reply carrying a
motor error code is counted (`motor_faults`) and its code goes into the state's `motor_error`, its temperature
into `temperature`: the loop's plausibility gate then damps. Send failures are counted per frame (`send_errors`); cycles with a value outside the motors'
MIT ranges (clamped when packed) as `range_clamped`.

Entering and leaving motor mode and setting the zero are never done implicitly: `request_special` queues the
frame and the next `send` delivers it to every motor instead of the commands.

Bus load: one command (8 bytes, ~130 bits with stuffing) and one reply (6 bytes, ~110 bits) per motor per cycle;
at 1 Mbit/s and 500 Hz a bus carries at most ~8 motors, so the default is one bus per leg as on the
Mini Cheetah.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import can
import numpy as np

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets

from go1_hw_bridge.errors import ConfigError, ProtocolError, TransportOpenError
from go1_hw_bridge.mit_protocol import (
    ENTER_MOTOR_MODE,
    EXIT_MOTOR_MODE,
    MOTOR_ERRORS,
    SET_ZERO,
    MitCommand,
    MitRanges,
    pack_command,
    unpack_reply,
)
from go1_hw_bridge.signals import RobotState

N = spec.NUM_JOINTS
COMMAND_FRAME_BITS: int = 130  # 8 data bytes, standard id, with typical bit stuffing
REPLY_FRAME_BITS: int = 110  # 6 data bytes
SPECIAL_REQUESTS: dict[str, bytes] = {
    "enter_motor_mode": ENTER_MOTOR_MODE, "exit_motor_mode": EXIT_MOTOR_MODE, "set_zero": SET_ZERO,
}


_MIT_DEFAULTS = MitRanges()


@dataclass(frozen=True)
class CanConfig:
    interface: str = "socketcan"  # python-can interface: socketcan, pcan, kvaser, virtual, ...
    channels: tuple[str, ...] = ("can0", "can1", "can2", "can3")  # one bus per leg
    bitrate: int = 1_000_000  # bit/s (applied by interfaces that set it; socketcan is set with `ip link`)
    joint_bus: tuple[int, ...] = (0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3)  # index into channels, robot order
    motor_ids: tuple[int, ...] = (1, 2, 3) * 4  # CAN id of each joint's motor on its bus
    master_id: int = 0  # id the motors reply to (CAN_MASTER)
    direction: tuple[float, ...] = (1.0,) * N  # +1 or -1 per joint
    zero_offset: tuple[float, ...] = (0.0,) * N  # rad, joint angle at motor position 0
    send_timeout: float = 0.0  # s a frame may wait for room in the transmit queue (0 = never block the loop)
    # MIT full-scale ranges of the motors, flat because ROS parameters are; defaults from MitRanges.
    p_min: float = _MIT_DEFAULTS.p_min
    p_max: float = _MIT_DEFAULTS.p_max
    v_min: float = _MIT_DEFAULTS.v_min
    v_max: float = _MIT_DEFAULTS.v_max
    kp_min: float = _MIT_DEFAULTS.kp_min
    kp_max: float = _MIT_DEFAULTS.kp_max
    kd_min: float = _MIT_DEFAULTS.kd_min
    kd_max: float = _MIT_DEFAULTS.kd_max
    t_min: float = _MIT_DEFAULTS.t_min
    t_max: float = _MIT_DEFAULTS.t_max

    @property
    def ranges(self) -> MitRanges:
        return MitRanges(**{f.name: getattr(self, f.name) for f in fields(MitRanges)})

    def problems(self) -> list[str]:
        out = list(self.ranges.problems())
        for name in ("joint_bus", "motor_ids", "direction", "zero_offset"):
            if len(getattr(self, name)) != N:
                out.append(f"{name} needs {N} entries (robot order), got {len(getattr(self, name))}")
        if out:
            return out
        if not self.channels:
            out.append("channels must name at least one bus")
        if any(not 0 <= b < len(self.channels) for b in self.joint_bus):
            out.append(f"joint_bus entries must index channels (0..{len(self.channels) - 1}), "
                       f"got {list(self.joint_bus)}")
        if any(not 0 < i <= 0x7FF or i == self.master_id for i in self.motor_ids):
            out.append(f"motor_ids must be 11-bit ids other than master_id {self.master_id}, "
                       f"got {list(self.motor_ids)}")
        pairs = list(zip(self.joint_bus, self.motor_ids))
        if len(set(pairs)) != N:
            out.append(f"joint_bus and motor_ids: two joints share a bus and id: {pairs}")
        if any(d not in (-1.0, 1.0) for d in self.direction):
            out.append(f"direction entries must be 1.0 or -1.0, got {list(self.direction)}")
        if not self.send_timeout >= 0.0:
            out.append(f"send_timeout must be >= 0, got {self.send_timeout}")
        return out


def bus_load(config: CanConfig, rate_hz: float) -> list[float]:
    """Estimated fraction of each bus's bandwidth used by commands and replies at `rate_hz`."""
    per_bus = np.bincount(np.asarray(config.joint_bus), minlength=len(config.channels))
    return [float(n * (COMMAND_FRAME_BITS + REPLY_FRAME_BITS) * rate_hz / config.bitrate) for n in per_bus]


@dataclass
class _Latest:
    time: np.ndarray = field(default_factory=lambda: np.full(N, -np.inf))
    q: np.ndarray = field(default_factory=lambda: np.zeros(N))
    dq: np.ndarray = field(default_factory=lambda: np.zeros(N))
    tau: np.ndarray = field(default_factory=lambda: np.zeros(N))
    temperature: np.ndarray = field(default_factory=lambda: np.full(N, np.nan))
    error: np.ndarray = field(default_factory=lambda: np.zeros(N, dtype=np.int64))


class MitCanTransport:
    """Commands out and replies in for the 12 joints; `bus_factory(channel)` opens one python-can bus."""

    def __init__(self, config: CanConfig, bus_factory: Callable[[str], can.BusABC] | None = None) -> None:
        problems = config.problems()
        if problems:
            raise ConfigError("; ".join(problems))
        self.config = config
        self._ranges = config.ranges
        open_bus = bus_factory or (lambda ch: can.Bus(interface=config.interface, channel=ch, bitrate=config.bitrate))
        self._buses: list[can.BusABC] = []
        try:
            for channel in config.channels:
                self._buses.append(open_bus(channel))
        except (can.CanError, OSError, ValueError, ImportError) as err:
            self.close()
            raise TransportOpenError(f"cannot open CAN bus '{channel}' ({config.interface}): {err}") from err
        self._joint_of = {(b, i): j for j, (b, i) in enumerate(zip(config.joint_bus, config.motor_ids))}
        self._direction = np.asarray(config.direction, dtype=np.float64)
        self._offset = np.asarray(config.zero_offset, dtype=np.float64)
        self._latest = _Latest()
        self._new = False
        self._special: bytes | None = None
        self._special_lock = threading.Lock()
        self.motor_mode = False  # what was last requested; the firmware does not report it
        self.counters: Counter[str] = Counter()
        self.last_error = ""

    # --- explicit motor-mode changes (service threads) ---------------------------------------------------
    def request_special(self, name: str) -> tuple[bool, str]:
        """Queue enter_motor_mode, exit_motor_mode or set_zero for every motor; delivered by the next send."""
        if name not in SPECIAL_REQUESTS:
            return False, f"unknown request '{name}'; valid: {', '.join(SPECIAL_REQUESTS)}"
        if name == "set_zero" and self.motor_mode:
            return False, "set_zero only outside motor mode (the position would jump under load): exit_motor_mode first"
        with self._special_lock:
            if self._special is not None:
                return False, "another motor-mode request is still being sent"
            self._special = SPECIAL_REQUESTS[name]
        if name != "set_zero":
            self.motor_mode = name == "enter_motor_mode"
        return True, f"{name} sent to {N} motors"

    # --- the cycle (loop thread) -------------------------------------------------------------------------
    def receive(self, now: float) -> RobotState | None:
        for b, bus in enumerate(self._buses):
            while True:
                try:
                    msg = bus.recv(timeout=0.0)
                except (can.CanError, OSError) as err:
                    self.counters["bus_errors"] += 1
                    self.last_error = f"bus {self.config.channels[b]}: {err}"
                    break
                if msg is None:
                    break
                try:
                    self._handle(b, msg, now)
                except ProtocolError as err:
                    self.counters[err.counter] += 1
        latest = self._latest
        if not self._new or not np.all(np.isfinite(latest.time)):
            return None
        self._new = False
        return RobotState(
            stamp=float(latest.time.min()), q=latest.q.copy(), dq=latest.dq.copy(), tau_est=latest.tau.copy(),
            temperature=latest.temperature.copy(), motor_error=latest.error.copy(),
        )

    def _handle(self, bus: int, msg: can.Message, now: float) -> None:
        if msg.is_error_frame:
            self.counters["bus_errors"] += 1
            return
        if msg.is_extended_id or msg.arbitration_id != self.config.master_id or msg.is_remote_frame:
            self.counters["unknown_id"] += 1
            return
        reply = unpack_reply(bytes(msg.data), self._ranges)
        joint = self._joint_of.get((bus, reply.motor_id))
        if joint is None:
            self.counters["unknown_id"] += 1
            return
        latest = self._latest
        if reply.error:
            self.counters["motor_faults"] += 1
            what = MOTOR_ERRORS.get(reply.error, f"error code {reply.error}")
            self.last_error = f"{spec.JOINT_SHORT_NAMES[joint]}: {what}"
        latest.error[joint] = reply.error
        d = self._direction[joint]
        latest.q[joint] = d * reply.p + self._offset[joint]
        latest.dq[joint] = d * reply.v
        latest.tau[joint] = d * reply.t
        if reply.temperature is not None:
            latest.temperature[joint] = reply.temperature
        latest.time[joint] = now
        self._new = True

    def send(self, targets: JointTargets) -> None:
        with self._special_lock:
            special, self._special = self._special, None
        d, offset, r = self._direction, self._offset, self._ranges
        p, v, t = d * (targets.q - offset), d * targets.dq, d * targets.tau
        if special is None and (
            np.any((p < r.p_min) | (p > r.p_max)) or np.any((v < r.v_min) | (v > r.v_max))
            or np.any((t < r.t_min) | (t > r.t_max)) or np.any(targets.kp > r.kp_max) or np.any(targets.kd > r.kd_max)
        ):
            self.counters["range_clamped"] += 1  # pack_command clamps to what the firmware can represent
        for j in range(N):
            data = special if special is not None else pack_command(
                MitCommand(float(p[j]), float(v[j]), float(targets.kp[j]), float(targets.kd[j]), float(t[j])),
                self._ranges,
            )
            msg = can.Message(arbitration_id=self.config.motor_ids[j], data=data, is_extended_id=False)
            try:
                self._buses[self.config.joint_bus[j]].send(msg, timeout=self.config.send_timeout)
            except (can.CanError, OSError):
                self.counters["send_errors"] += 1

    def wire_image(self, t: JointTargets) -> JointTargets:
        """What the motors decode from `t`: each value clamped into the MIT ranges and quantized as
        `pack_command` packs it, back in the joint frame."""
        d, offset, r = self._direction, self._offset, self._ranges
        p, v, tau = d * (t.q - offset), d * t.dq, d * t.tau

        def quantized(x: np.ndarray, lo: float, hi: float, bits: int) -> np.ndarray:
            steps = (1 << bits) - 1
            u = np.floor((np.clip(x, lo, hi) - lo) * steps / (hi - lo))
            return u * (hi - lo) / steps + lo

        return JointTargets(
            d * quantized(p, r.p_min, r.p_max, 16) + offset, d * quantized(v, r.v_min, r.v_max, 12),
            quantized(t.kp, r.kp_min, r.kp_max, 12), quantized(t.kd, r.kd_min, r.kd_max, 12),
            d * quantized(tau, r.t_min, r.t_max, 12),
        )

    def close(self) -> None:
        for bus in self._buses:
            bus.shutdown()
        self._buses = []
