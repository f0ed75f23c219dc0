"""can_motor_emulator: MIT-mode motors on a python-can bus, for tests and for users without motors.

Each motor behaves as the firmware facts describe (mit_can_motor.md): it answers every frame addressed to its
id with a reply to the master id (motor id in data[0]); FC enters motor mode, FD leaves it, FE sets the zero
and keeps the motor silent for `zero_silence` s; commands are applied only in motor mode, as
tau = kp (p_des - p) + kd (v_des - v) + t_ff clamped to the torque range; with `can_timeout` > 0 a motor in
motor mode that hears no command for that long zeroes kp, kd and t_ff (the STM32 firmware's CAN_TIMEOUT).
The load is a rotor-plus-link inertia with viscous friction, integrated to the present time whenever a frame
arrives (no timer thread), in sub-steps of at most 0.5 ms.

Use it with an interface other processes can share (socketcan on vcan0, a real adapter), or with python-can's
`virtual` interface inside one process (the tests do that):
    can_motor_emulator --interface socketcan --channel vcan0 --ids 1 2 3
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import can

from go1_hw_bridge.errors import ProtocolError
from go1_hw_bridge.mit_protocol import (
    ENTER_MOTOR_MODE,
    EXIT_MOTOR_MODE,
    REPLY_LENGTHS,
    SET_ZERO,
    MitCommand,
    MitRanges,
    MitReply,
    pack_reply,
    unpack_command,
)

MAX_SUBSTEP: float = 0.0005  # s


@dataclass
class MotorPhysics:
    inertia: float = 0.01  # kg m^2 at the output
    friction: float = 0.05  # N m s/rad viscous


class EmulatedMotor:
    """One MIT-mode motor: mode, encoder zero, last command, and a 1-DoF load."""

    def __init__(self, motor_id: int, ranges: MitRanges, physics: MotorPhysics, now: float) -> None:
        self.motor_id, self.ranges, self.physics = motor_id, ranges, physics
        self.motor_mode = False
        self.position = 0.0  # rad, shaft angle from the encoder's own origin
        self.zero = 0.0  # rad, encoder reading taken as p = 0
        self.velocity = 0.0
        self.torque = 0.0
        self.command = MitCommand(0.0, 0.0, 0.0, 0.0, 0.0)
        self.command_time = now
        self.silent_until = -math.inf
        self._time = now

    @property
    def p(self) -> float:
        return self.position - self.zero

    def advance(self, now: float, can_timeout: float) -> None:
        while self._time < now:
            dt = min(MAX_SUBSTEP, now - self._time)
            self._time += dt
            c, r = self.command, self.ranges
            timed_out = can_timeout > 0.0 and self._time - self.command_time > can_timeout
            if self.motor_mode and not timed_out:
                tau = c.kp * (c.p - self.p) + c.kd * (c.v - self.velocity) + c.t
                self.torque = min(max(tau, r.t_min), r.t_max)
            else:
                self.torque = 0.0
            accel = (self.torque - self.physics.friction * self.velocity) / self.physics.inertia
            self.velocity += accel * dt  # semi-implicit Euler: velocity first
            self.position += self.velocity * dt

    def handle(self, data: bytes, now: float) -> bool:
        """Apply one frame's data; False while the motor is silent (after set-zero)."""
        if now < self.silent_until:
            return False
        if data == ENTER_MOTOR_MODE:
            self.motor_mode = True
            self.command, self.command_time = MitCommand(0.0, 0.0, 0.0, 0.0, 0.0), now
        elif data == EXIT_MOTOR_MODE:
            self.motor_mode = False
        elif data == SET_ZERO:
            self.zero = self.position
            return True
        elif self.motor_mode:
            self.command, self.command_time = unpack_command(data, self.ranges), now
        return True


class MitMotorEmulator:
    """Motors sharing one bus; `poll` handles one frame, `run` until stopped."""

    def __init__(
        self,
        bus: can.BusABC,
        motor_ids: Sequence[int],
        ranges: MitRanges = MitRanges(),
        master_id: int = 0,
        reply_length: int = 6,
        physics: MotorPhysics = MotorPhysics(),
        zero_silence: float = 1.0,
        can_timeout: float = 0.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if reply_length not in REPLY_LENGTHS:
            raise ValueError(f"reply_length must be one of {REPLY_LENGTHS}, got {reply_length}")
        self.bus, self.ranges, self.master_id, self.reply_length = bus, ranges, master_id, reply_length
        self.zero_silence, self.can_timeout, self._clock = zero_silence, can_timeout, clock
        now = clock()
        self.motors = {i: EmulatedMotor(i, ranges, physics, now) for i in motor_ids}
        self.counters: Counter[str] = Counter()

    def poll(self, timeout: float) -> None:
        msg = self.bus.recv(timeout=timeout)
        if msg is None or msg.is_error_frame or msg.is_extended_id:
            return
        motor = self.motors.get(msg.arbitration_id)
        if motor is None:
            return  # another node's frame (or our own replies on a shared bus)
        now = self._clock()
        motor.advance(now, self.can_timeout)
        try:
            answer = motor.handle(bytes(msg.data), now)
        except ProtocolError:
            self.counters["bad_commands"] += 1
            return
        if bytes(msg.data) == SET_ZERO:
            motor.silent_until = now + self.zero_silence
            self.counters["zeroed"] += 1
            return
        if answer:
            reply = MitReply(motor.motor_id, motor.p, motor.velocity, motor.torque, temperature=30.0)
            data = pack_reply(reply, self.ranges, self.reply_length)
            self.bus.send(can.Message(arbitration_id=self.master_id, data=data, is_extended_id=False))
            self.counters["replies"] += 1

    def run(self, stop: threading.Event) -> None:
        while not stop.is_set():
            self.poll(timeout=0.05)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--interface", default="socketcan", help="python-can interface (socketcan, virtual, ...)")
    ap.add_argument("--channel", default="vcan0", help="bus channel")
    ap.add_argument("--bitrate", type=int, default=1_000_000)
    ap.add_argument("--ids", type=int, nargs="+", default=[1, 2, 3], help="CAN ids of the emulated motors")
    ap.add_argument("--master-id", type=int, default=0)
    ap.add_argument("--reply-length", type=int, default=6, choices=REPLY_LENGTHS)
    ap.add_argument("--zero-silence", type=float, default=1.0, help="s without replies after set-zero")
    ap.add_argument("--can-timeout", type=float, default=0.0, help="s without commands before zeroing them; 0 = off")
    ap.add_argument("--duration", type=float, default=0.0, help="s to run; 0 = until Ctrl-C")
    for name in ("p", "v", "kp", "kd", "t"):
        default = getattr(MitRanges(), f"{name}_max")
        ap.add_argument(f"--{name}-max", type=float, default=default, help=f"{name} full scale (min -max; 0 for gains)")
    args = ap.parse_args(argv)
    ranges = MitRanges(
        p_min=-args.p_max, p_max=args.p_max, v_min=-args.v_max, v_max=args.v_max, kp_max=args.kp_max,
        kd_max=args.kd_max, t_min=-args.t_max, t_max=args.t_max,
    )
    try:
        bus = can.Bus(interface=args.interface, channel=args.channel, bitrate=args.bitrate)
    except (can.CanError, OSError, ValueError, ImportError) as err:
        print(f"can_motor_emulator: cannot open {args.interface} {args.channel}: {err}", file=sys.stderr)
        return 1
    emulator = MitMotorEmulator(
        bus, args.ids, ranges, args.master_id, args.reply_length, zero_silence=args.zero_silence,
        can_timeout=args.can_timeout,
    )
    stop = threading.Event()
    if args.duration > 0.0:
        threading.Timer(args.duration, stop.set).start()
    print(f"can_motor_emulator: motors {args.ids} on {args.interface} {args.channel}", flush=True)
    try:
        emulator.run(stop)
    except KeyboardInterrupt:
        pass
    finally:
        bus.shutdown()
        print(f"can_motor_emulator: {dict(emulator.counters)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
