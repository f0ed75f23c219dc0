"""Transport `udp`: the Go1 low-level interface through Unitree's official SDK binding (`robot_interface`).

The SDK owns the socket and the wire format (`UDP(0xff, local_port, robot_ip, robot_port)`, `InitCmdData`,
`SetSend` + `Send`, `Recv` + `GetRecv`); this module converts between its LowCmd/LowState objects and the
bridge's JointTargets/RobotState, and turns its return codes into counted errors.

What the SDK lets us see of bad input (measured against the binding, see test_transport_udp.py):
* `Recv()` returns 0 for a valid packet, -1 when nothing arrived, and also -1 for wrong head bytes (FE EF);
  -3 for a CRC mismatch, which is also what a truncated datagram gives (the CRC is checked over 807 bytes).
  Several queued packets are consumed by one call; the newest wins (the others are neither used nor counted: a
  bad packet followed by another before the next cycle's read does not show in the counters).
* An oversized datagram is cut to 807 bytes by `recv`: it passes if those bytes are a valid LowState.
* It checks neither the level flag, nor values, nor order. Here: a levelFlag other than low-level damps
  (`WrongLevelError`); values are left to impaired_loco.plausibility (the loop's one gate for every transport;
  the motor's mode byte becomes `motor_error` unless it is servo or damping); order with the robot's `tick`
  (wrap-around safe): the same tick with the same joint readings again is a repeated packet or a frozen stream
  (`FrozenStateError`; the same tick with new readings is a second reply within the board's millisecond, kept),
  an older one stale, one
  further ahead than the time since the last state allows at the fastest documented tick rate (us) is refused
  (`TickJumpError`) and not adopted. A replay is not a restart: ticks the current stream has already passed
  (over the last `SEEN_WINDOW` s of it, up to the last one) are a recording played back, never re-synced to; `REPLAY_RUN` of them in a row with nothing live between damp once (`ReplayedStreamError`), every later one
  is refused and counted (`replayed_state`), and the live stream, if it goes on beside the replay, is followed.
  A robot that restarted its counter is re-synced to, with a `StateLossError` (the bridge damps until an
  operator re-enables), only when its new ticks were never seen, start near zero (`RESTART_TICKS`) and come
  with the joints at rest (`REST_SPEED`: a board that rebooted drove no motor), `TICK_RESYNC` in a row that
  advance among themselves. CAN motors have no counter: there only the plausibility gate's jump check stands
  between a replay and the motors.
* A local port that cannot be bound is only printed by the SDK, which then sends from a random port: the port
  is checked here first.
"""

from __future__ import annotations

import ipaddress
import math
import socket
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets

from go1_hw_bridge.errors import (
    BadCrcError,
    ConfigError,
    FrozenStateError,
    ProtocolError,
    ReplayedStateError,
    ReplayedStreamError,
    SendError,
    StaleStateError,
    StateLossError,
    TickJumpError,
    TransportOpenError,
    WrongLevelError,
)
from go1_hw_bridge.go1_protocol import KD_SCALE, KP_SCALE, LEVEL_LOW, MODE_DAMPING, MODE_SERVO, TAU_SCALE
from go1_hw_bridge.signals import RobotState

RECV_OK, RECV_NOTHING, RECV_CRC = 0, -1, -3  # UDP::Recv() return codes (-2 is a timeout, blocking mode only)
TICK_RESYNC: int = 50  # refused ticks in a row, advancing among themselves, taken as a restarted counter
TICK_RATE_MAX: float = 1e6  # ticks/s: the SDK documents tick in ms (go1 branch) or us (v3.8.0); allow the faster
TICK_SLACK: float = 0.1  # s added to the time since the last state when bounding a tick's advance
REPLAY_RUN: int = 5  # ticks already passed, in a row, that make the stream a replay (10 ms at 500 Hz)
RESTART_TICKS: int = int(60 * TICK_RATE_MAX)  # a restarted board's first ticks: within a minute of boot (us)
REST_SPEED: float = 1.0  # rad/s: every joint of a robot whose board restarted is at rest (noise ~0.3 rad/s)
SEEN_WINDOW: int = 600  # s of passed ticks remembered (a us counter wraps in 71 min: all of it would be "seen")
MOTOR_MODES_OK: frozenset[int] = frozenset({MODE_SERVO, MODE_DAMPING})  # others: overheat 0x08, unknown
N = spec.NUM_JOINTS


@dataclass(frozen=True)
class UdpConfig:
    robot_ip: str = "192.168.123.10"  # the Go1's motor-control board (UDP_SERVER_IP_BASIC)
    robot_port: int = 8007  # UDP_SERVER_PORT
    local_port: int = 8080  # the SDK's UDP_CLIENT_PORT
    foot_force_scale: float = 1.0  # N per raw footForce unit (calibrate on the robot; the emulator sends N)

    def problems(self) -> list[str]:
        out = []
        try:
            ipaddress.IPv4Address(self.robot_ip)
        except ValueError:
            out.append(f"robot_ip must be an IPv4 address, got '{self.robot_ip}'")
        for name in ("robot_port", "local_port"):
            if not 1 <= getattr(self, name) <= 65535:
                out.append(f"{name} must be in 1..65535, got {getattr(self, name)}")
        if not self.foot_force_scale > 0.0:
            out.append(f"foot_force_scale must be > 0, got {self.foot_force_scale}")
        return out


def _check_port_free(port: int) -> None:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.bind(("", port))
    except OSError as err:
        raise TransportOpenError(f"local UDP port {port} cannot be bound ({err.strerror}): is another bridge or "
                                 "SDK program running?") from err
    finally:
        probe.close()


class SdkUdpTransport:
    """LowCmd out, LowState in, through `robot_interface.UDP` in non-blocking mode."""

    def __init__(self, config: UdpConfig) -> None:
        problems = config.problems()
        if problems:
            raise ConfigError("; ".join(problems))
        try:
            from unitree_legged_sdk import robot_interface as sdk
        except ImportError as err:
            raise TransportOpenError(
                f"the Go1 SDK binding is not installed ({err}); pip install unitree-legged-sdk==3.8.20231105"
            ) from err
        _check_port_free(config.local_port)
        self.config = config
        self.counters: Counter[str] = Counter()
        self._udp = sdk.UDP(LEVEL_LOW, config.local_port, config.robot_ip, config.robot_port)
        self._cmd = sdk.LowCmd()
        self._state = sdk.LowState()
        self._udp.InitCmdData(self._cmd)
        # pybind returns references into the C++ arrays: writing a field of these writes the command.
        self._motors = self._cmd.motorCmd[:N]
        self._last_tick: int | None = None
        self._last_tick_time = 0.0
        # One tick a second of the stream followed (since the start or the last re-sync), SEEN_WINDOW s of them:
        # the ticks from the oldest to the last one are "seen".
        self._seen: deque[int] = deque(maxlen=SEEN_WINDOW)
        self._seen_time = -math.inf
        self._replayed_in_a_row = 0
        self._refused_tick: tuple[int, float] | None = None
        self._refused_in_a_row = 0
        self._last_readings: tuple[np.ndarray, np.ndarray] = (np.empty(0), np.empty(0))

    def receive(self, now: float) -> RobotState | None:
        code = self._udp.Recv()
        if code == RECV_NOTHING:
            self.counters["cycles_without_state"] += 1
            return None
        if code == RECV_CRC:
            raise BadCrcError("LowState failed its CRC (corrupted or truncated datagram)")
        if code != RECV_OK:
            raise ProtocolError(f"UDP.Recv() returned {code}")
        self._udp.GetRecv(self._state)
        s = self._state
        if s.levelFlag != LEVEL_LOW:
            raise WrongLevelError(f"LowState levelFlag {s.levelFlag:#04x}, not low-level {LEVEL_LOW:#04x}: is the "
                                  "robot in low-level mode?")
        motors = s.motorState[:N]
        modes = np.array([m.mode for m in motors])
        imu = s.imu
        state = RobotState(
            stamp=now,
            q=np.array([m.q for m in motors]),
            dq=np.array([m.dq for m in motors]),
            tau_est=np.array([m.tauEst for m in motors]),
            temperature=np.array([m.temperature for m in motors], dtype=np.float64),
            quaternion=np.array(imu.quaternion, dtype=np.float64),
            gyro=np.array(imu.gyroscope, dtype=np.float64),
            acc=np.array(imu.accelerometer, dtype=np.float64),
            foot_force=np.maximum(np.array(s.footForce, dtype=np.float64) * self.config.foot_force_scale, 0.0),
            tick=int(s.tick),
            motor_error=np.where(np.isin(modes, list(MOTOR_MODES_OK)), 0, modes),
        )
        self._check_order(state, now)
        return state

    def wireless_remote(self) -> bytes:
        """The 40 wirelessRemote bytes of the last LowState received (go1_hw_bridge.remote decodes them)."""
        return bytes(self._state.wirelessRemote)

    def _advance_ok(self, tick: int, since: int, since_time: float, now: float) -> int:
        """0 when `tick` is `since` again, 1 when a plausible advance over the time between, -1 otherwise."""
        diff = (tick - since) & 0xFFFFFFFF
        if diff == 0:
            return 0
        return 1 if diff <= (max(now - since_time, 0.0) + TICK_SLACK) * TICK_RATE_MAX else -1

    def _check_order(self, state: RobotState, now: float) -> None:
        tick, last = state.tick, self._last_tick
        verdict = 1 if last is None else self._advance_ok(tick, last, self._last_tick_time, now)
        if verdict == 0:
            previous = self._last_readings
            if np.array_equal(previous[0], state.q) and np.array_equal(previous[1], state.dq):
                raise FrozenStateError(f"LowState tick {tick} again with the same readings: a repeated packet or a "
                                       "frozen stream")
            verdict = 1
        if verdict == 1:
            if now - self._seen_time >= 1.0:
                self._seen.append(tick)
                self._seen_time = now
            self._last_tick, self._last_tick_time, self._refused_in_a_row = tick, now, 0
            self._replayed_in_a_row = 0
            self._last_readings = (state.q, state.dq)
            return
        previous = self._refused_tick
        run = previous is not None and self._advance_ok(tick, previous[0], previous[1], now) == 1
        self._refused_tick = (tick, now)
        oldest = self._seen[0]
        if ((tick - oldest) & 0xFFFFFFFF) <= ((last - oldest) & 0xFFFFFFFF):
            self._refused_in_a_row = 0  # a tick seen before: whatever comes next, this is no restart
            self._replayed_in_a_row = self._replayed_in_a_row + 1 if run else 1
            behind = (last - tick) & 0xFFFFFFFF
            if self._replayed_in_a_row == REPLAY_RUN:
                raise ReplayedStreamError(f"LowState stream replayed: {REPLAY_RUN} states in a row with ticks "
                                          f"already passed ({behind} behind {last}): refused, damping")
            if self._replayed_in_a_row > REPLAY_RUN:
                raise ReplayedStateError(f"LowState tick {tick} replayed ({behind} behind {last}): refused")
            raise StaleStateError(f"LowState tick {tick} is older than {last} (delayed or reordered)")
        self._replayed_in_a_row = 0
        at_rest = tick < RESTART_TICKS and bool(np.all(np.abs(state.dq) <= REST_SPEED))
        self._refused_in_a_row = (self._refused_in_a_row + 1 if run else 1) if at_rest else 0
        if self._refused_in_a_row >= TICK_RESYNC:
            self._last_tick, self._last_tick_time, self._refused_in_a_row = tick, now, 0
            self._seen.clear()
            self._seen.append(tick)
            self._seen_time = now
            raise StateLossError(f"LowState ticks restarted ({TICK_RESYNC} in a row out of order from near zero, "
                                 f"joints at rest, now {tick}): re-synced; damping until an operator re-enables")
        if ((tick - last) & 0xFFFFFFFF) > 0x7FFFFFFF:
            raise StaleStateError(f"LowState tick {tick} is older than {last} (delayed or reordered)")
        raise TickJumpError(f"LowState tick {tick} is {(tick - last) & 0xFFFFFFFF} ahead of {last}, more than "
                            f"{now - self._last_tick_time:.3f} s explain: refused")

    def wire_image(self, t: JointTargets) -> JointTargets:
        """What the motor board decodes from `t`: the LowCmd's float fields hold float32, and the SDK packs Kp, Kd,
        tau as int16 fixed point, truncating the float32 product toward zero (go1_protocol)."""
        def f32(v: np.ndarray) -> np.ndarray:
            return v.astype(np.float32)

        def fixed(v: np.ndarray, scale: float) -> np.ndarray:
            scaled = np.trunc(f32(v) * np.float32(scale))
            return np.minimum(np.maximum(scaled, -32768.0), 32767.0).astype(np.float64) / scale

        return JointTargets(f32(t.q).astype(np.float64), f32(t.dq).astype(np.float64), fixed(t.kp, KP_SCALE),
                            fixed(t.kd, KD_SCALE), fixed(t.tau, TAU_SCALE))

    def send(self, targets: JointTargets) -> None:
        q, dq, kp, kd, tau = (v.tolist() for v in (targets.q, targets.dq, targets.kp, targets.kd, targets.tau))
        for i, m in enumerate(self._motors):
            m.mode = MODE_SERVO
            m.q, m.dq, m.Kp, m.Kd, m.tau = q[i], dq[i], kp[i], kd[i], tau[i]
        self._udp.SetSend(self._cmd)
        if self._udp.Send() < 0:
            raise SendError("UDP.Send() failed")

    def close(self) -> None:
        # The binding closes its socket when the object goes.
        del self._udp
