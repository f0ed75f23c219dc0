"""go1_emulator: the robot side of the Go1 low-level UDP protocol, backed by the project's MuJoCo model.

Byte for byte what the SDK expects: it receives 614-byte LowCmd datagrams on `--port` (8007), checks length,
head (FE EF), level (FF) and CRC, and answers every valid one at once with an 807-byte LowState (plain CRC) to
the sender, as the motor board does. Bad datagrams are counted and dropped.

Physics: `impaired_loco.model.load_model(variant)` with its actuators as plain torque motors
(`impaired_loco.model.to_torque_motors`), stepped in real time at `--timestep` (default 1 ms, PHYSICS_STEP).
Every step applies, per motor, the board's law to the last command received: tau = kp (q* - q) +
kd (dq* - dq) + tau_ff clamped to TORQUE_LIMIT (model.pd_torque), with the wire's fixed-point quantization since
it decodes the real packet. Assumptions where the firmware is undocumented: q* = PosStopF drops the kp term,
dq* = VelStopF drops the kd term, a motor in mode 0x00 ("damping") gets -DAMPING_KD dq, and before the first
command the motors are off. Like the real board, the last command is held until the next one: the bridge's
watchdog is what puts the robot in damping.

The robot starts lying on the floor (`--start lying`) or standing in the home pose (`--start standing`).
`--remote-script FILE` plays a scripted handheld remote in every LowState's wirelessRemote (YAML: a list of
{t, buttons, lx, ly, rx, ry, l2}, t in s from the emulator's start; go1_hw_bridge.remote.parse_script).
`--summary FILE` writes, at exit, where the trunk went (for walking checks) and the counters.
"""

from __future__ import annotations

import argparse
import json
import math
import select
import signal
import socket
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import mujoco
import numpy as np

from impaired_loco import model as go1
from impaired_loco import robot_spec as spec
from impaired_loco.attitude import quat_to_rpy, tilt

from go1_hw_bridge import remote
from go1_hw_bridge.errors import ProtocolError
from go1_hw_bridge.go1_protocol import (
    MODE_SERVO,
    NUM_MOTORS,
    POS_STOP_F,
    VEL_STOP_F,
    LowStateFields,
    MotorCommands,
    decode_low_cmd,
    encode_low_state,
)

N = spec.NUM_JOINTS
STARTS: tuple[str, ...] = ("lying", "standing")
MAX_DATAGRAM: int = 4096  # read whole oversized datagrams, so that their size is seen and counted
RESYNC_STEPS: int = 50  # steps behind real time after which the emulator stops catching up
# The board's PD is explicit here: stable while dt * kd / I < 2. The lightest Go1 joint (I ~ 0.006 kg m^2 with a
# folded leg) at the safety layer's kd cap of 10 needs dt <= ~1 ms; the real board runs its loop far faster.
PHYSICS_STEP: float = 0.001  # s
MOTOR_TEMPERATURE: int = 30  # deg C reported


class Go1Board:
    """The MuJoCo Go1 and its 12 motor boards."""

    def __init__(self, variant: str = "full", start: str = "lying", timestep: float = PHYSICS_STEP) -> None:
        if start not in STARTS:
            raise ValueError(f"start must be one of {', '.join(STARTS)}, got '{start}'")
        self.model = go1.load_model(variant)
        go1.to_torque_motors(self.model)
        self.model.opt.timestep = timestep
        self.data = mujoco.MjData(self.model)
        self.ids = go1.ModelIds.of(self.model)
        if start == "lying":
            go1.place_lying(self.model, self.data)
        else:
            go1.reset_to_home(self.model, self.data)
        self._gyro = self.ids.sensor["imu_gyro"]
        self._acc = self.ids.sensor["imu_acc"]
        self._feet = [self.ids.sensor[f"{foot}_force"] for foot in spec.FOOT_NAMES]
        self.command: MotorCommands | None = None
        self.tau = np.zeros(N)
        self.steps = 0

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.qpos[self.ids.qpos_joints].copy(), self.data.qvel[self.ids.qvel_joints].copy()

    def motor_torque(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The boards' law for the last command (zero before the first one)."""
        c = self.command
        if c is None:
            return np.zeros(N)
        q_t, dq_t, kp, kd, tau = c.q[:N], c.dq[:N], c.kp[:N], c.kd[:N], c.tau[:N]
        no_pos = np.abs(q_t) >= 0.5 * POS_STOP_F
        no_vel = np.abs(dq_t) >= 0.5 * VEL_STOP_F
        kp = np.where(no_pos, 0.0, kp)
        kd = np.where(no_vel, 0.0, kd)
        servo = go1.pd_torque(np.where(no_pos, q, q_t), np.where(no_vel, 0.0, dq_t), kp, kd, tau, q, dq)
        damping = np.clip(-spec.DAMPING_KD * dq, -spec.TORQUE_LIMIT, spec.TORQUE_LIMIT)
        return np.where(c.mode[:N] == MODE_SERVO, servo, damping)

    def step(self) -> None:
        q, dq = self.joint_state()
        self.tau = self.motor_torque(q, dq)
        self.data.ctrl[:] = self.tau
        mujoco.mj_step(self.model, self.data)
        self.steps += 1

    def low_state(self, tick: int) -> LowStateFields:
        q, dq = self.joint_state()
        d = self.data
        pad = NUM_MOTORS - N

        def motors(values: np.ndarray) -> np.ndarray:
            return np.concatenate([values, np.zeros(pad)])

        quat = d.qpos[3:7].copy()
        feet = np.array([d.sensordata[s][0] for s in self._feet])
        mode = np.full(NUM_MOTORS, MODE_SERVO, dtype=np.uint8)
        if self.command is not None:
            mode = self.command.mode.copy()
        return LowStateFields(
            motor_mode=mode, q=motors(q), dq=motors(dq), ddq=motors(d.qacc[self.ids.qvel_joints]),
            tau_est=motors(self.tau), temperature=np.full(NUM_MOTORS, MOTOR_TEMPERATURE, dtype=np.int8),
            quaternion=quat, gyroscope=d.sensordata[self._gyro].copy(), accelerometer=d.sensordata[self._acc].copy(),
            rpy=quat_to_rpy(quat), foot_force=feet, foot_force_est=feet, tick=tick, imu_temperature=MOTOR_TEMPERATURE,
        )

    def trunk(self) -> tuple[np.ndarray, float]:
        """Trunk position (m, world) and tilt (rad from vertical)."""
        return self.data.qpos[:3].copy(), float(tilt(self.data.qpos[3:7]))


class Go1Emulator:
    """UDP server in front of a Go1Board, paced in real time."""

    def __init__(self, board: Go1Board, host: str = "127.0.0.1", port: int = 8007,
                 remote_script: list[remote.ScriptStep] | None = None) -> None:
        self.board = board
        self.remote_script = remote_script or []
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.counters: Counter[str] = Counter()
        self._t0 = time.monotonic()
        pos, _ = board.trunk()
        self.start_position = pos
        self.min_height, self.max_tilt = float(pos[2]), 0.0

    def _tick(self) -> int:
        return int((time.monotonic() - self._t0) * 1000.0)  # ms, as the go1 branch's comm.h says

    def _serve_pending(self) -> None:
        while True:
            try:
                packet, peer = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable from an earlier reply: the peer has gone
                self.counters["socket_errors"] += 1
                continue
            try:
                self.board.command = decode_low_cmd(packet)
            except ProtocolError as err:
                self.counters[err.counter] += 1
                continue
            self.counters["commands"] += 1
            state = self.board.low_state(self._tick())
            state.wireless_remote = remote.encode(remote.script_state(self.remote_script, time.monotonic() - self._t0))
            try:
                self.sock.sendto(encode_low_state(state), peer)
                self.counters["states"] += 1
            except OSError:
                self.counters["socket_errors"] += 1

    def run(self, stop: threading.Event, duration: float = 0.0) -> None:
        dt = self.board.model.opt.timestep
        start = time.monotonic()
        deadline = start + dt
        while not stop.is_set() and (duration <= 0.0 or time.monotonic() - start < duration):
            remaining = deadline - time.monotonic()
            if remaining > 0.0:
                readable, _, _ = select.select([self.sock], [], [], remaining)
                if readable:
                    self._serve_pending()
                continue
            self.board.step()
            pos, tilt = self.board.trunk()
            self.min_height, self.max_tilt = min(self.min_height, float(pos[2])), max(self.max_tilt, tilt)
            deadline += dt
            behind = time.monotonic() - deadline
            if behind > RESYNC_STEPS * dt:
                self.counters["resyncs"] += 1
                deadline = time.monotonic() + dt

    def summary(self, wall: float) -> dict[str, object]:
        pos, tilt = self.board.trunk()
        return {
            "wall_s": wall,
            "sim_s": self.board.steps * self.board.model.opt.timestep,
            "start_position": self.start_position.tolist(),
            "end_position": pos.tolist(),
            "displacement_xy": float(np.linalg.norm(pos[:2] - self.start_position[:2])),
            "end_height": float(pos[2]),
            "min_height": self.min_height,
            "end_tilt_deg": math.degrees(tilt),
            "max_tilt_deg": math.degrees(self.max_tilt),
            "counters": dict(self.counters),
        }

    def close(self) -> None:
        self.sock.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--host", default="127.0.0.1", help="address to listen on (the robot's 192.168.123.10)")
    ap.add_argument("--port", type=int, default=8007, help="UDP port for LowCmd (UDP_SERVER_PORT)")
    ap.add_argument("--model", default="full", choices=go1.VARIANTS,
                    help="impaired_loco model variant; 'training' chatters when the trunk lies on the floor")
    ap.add_argument("--start", default="lying", choices=STARTS)
    ap.add_argument("--timestep", type=float, default=PHYSICS_STEP, help="physics step, s")
    ap.add_argument("--duration", type=float, default=0.0, help="s to run; 0 = until SIGINT/SIGTERM")
    ap.add_argument("--summary", type=Path, help="write a JSON summary here at exit")
    ap.add_argument("--remote-script", type=Path, help="YAML list of {t, buttons, lx, ly, rx, ry, l2}: the "
                    "handheld remote to play in wirelessRemote (t in s from start)")
    args = ap.parse_args(argv)
    script = None
    if args.remote_script:
        import yaml

        try:
            script = remote.parse_script(yaml.safe_load(args.remote_script.read_text()) or [])
        except (OSError, yaml.YAMLError, ValueError, TypeError) as err:
            print(f"go1_emulator: bad --remote-script {args.remote_script}: {err}", file=sys.stderr)
            return 2
    try:
        emulator = Go1Emulator(Go1Board(args.model, args.start, args.timestep), args.host, args.port, script)
    except OSError as err:
        print(f"go1_emulator: cannot listen on {args.host}:{args.port}: {err}", file=sys.stderr)
        return 1
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"go1_emulator: Go1 '{args.model}' {args.start}, LowCmd on {args.host}:{emulator.port}", flush=True)
    t0 = time.monotonic()
    emulator.run(stop, args.duration)
    summary = emulator.summary(time.monotonic() - t0)
    emulator.close()
    if args.summary:
        args.summary.write_text(json.dumps(summary, indent=2) + "\n")
    print(f"go1_emulator: {json.dumps(summary['counters'])}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
