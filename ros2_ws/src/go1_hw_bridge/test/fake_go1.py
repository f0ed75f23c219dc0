"""A scriptable fake Go1 on UDP, in a process of its own, and the test's handle on it.

The robot side is written with this package's codec (go1_protocol); the bridge under test talks to it through
the official SDK. It answers every LowCmd at once and logs each with its kernel arrival time.

Why a process: as a thread of the test process the fake shared the GIL with the probe's executor and with
pytest, and on two busy cores it missed the bridge's 2 ms cycles and 50 ms state watchdog on its own (the
bridge then damped, rightly, in tests about something else). Here it runs alone, SCHED_FIFO where this user may,
as the robot's board would. It never waits on the test: commands go to an append-only log file that the
handle's reader thread follows (a pipe would block the fake once a stalled test stopped draining it), and
scripting (state values, replies on or off, packets to inject) comes over a pipe the fake polls between
datagrams.
"""

from __future__ import annotations

import bisect
import os
import pickle
import select
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from impaired_loco import robot_spec as spec

from go1_hw_bridge import go1_protocol as p
from go1_hw_bridge.errors import ProtocolError

N = spec.NUM_JOINTS
HERE = Path(__file__).resolve().parent
# Linux's SO_TIMESTAMPNS (asm-generic value, x86_64 and arm64; Python's socket module does not export it): each
# datagram carries the CLOCK_REALTIME time the kernel queued it.
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_TIMESPEC = struct.Struct("@qq")
# One log record: kind, arrival time (time.monotonic, the same clock in every process), payload length.
_RECORD = struct.Struct("<cdI")
COMMAND, INJECTED = b"C", b"I"
# After an injected packet the fake leaves this many LowCmds unanswered (see _FakeRobot._let_the_bridge_read_it).
INJECT_HOLD = 2
CRC_OFFSET = 803  # LowState: the CRC32 over the bytes before it
STATE_FIELDS = ("q", "dq", "tau_est", "quaternion")


# Packets to inject, as functions of the state packet current when the fake sends them: a packet meant to be
# current must carry the tick of then, not of when it was queued (the fake answers on meanwhile, and an older
# tick is rightly stale to the bridge). Plain data, so that they cross into the fake's process.
@dataclass(frozen=True)
class FlipBit:
    """A bit flipped, CRC left as it was: a bad CRC."""
    offset: int
    mask: int

    def __call__(self, good: bytes) -> bytes:
        bad = bytearray(good)
        bad[self.offset] ^= self.mask
        return bytes(bad)


@dataclass(frozen=True)
class Resize:
    """Cut to `length` bytes or padded with zeros to it."""
    length: int

    def __call__(self, good: bytes) -> bytes:
        return good[: self.length] + bytes(max(self.length - len(good), 0))


@dataclass(frozen=True)
class Reseal:
    """`value` written at `offset`, CRC recomputed: a CRC-valid packet that says what `value` says."""
    offset: int
    value: bytes

    def __call__(self, good: bytes) -> bytes:
        bad = bytearray(good)
        bad[self.offset: self.offset + len(self.value)] = self.value
        bad[CRC_OFFSET: CRC_OFFSET + 4] = p.packet_crc(bytes(bad)).to_bytes(4, "little")
        return bytes(bad)


Injection = bytes | FlipBit | Resize | Reseal


class _FakeRobot:
    """The fake's process: answers each LowCmd with a LowState of its state, logs it, obeys the control pipe."""

    def __init__(self, port: int, log_fd: int, control_fd: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.setblocking(False)
        self.log_fd, self.control_fd = log_fd, control_fd
        self.state = {"q": spec.DEFAULT_JOINT_POS.copy(), "dq": np.zeros(N), "tau_est": np.zeros(N),
                      "quaternion": np.array([1.0, 0.0, 0.0, 0.0])}
        self.replying = True
        self.remote = bytes(40)  # LowState.wirelessRemote (go1_hw_bridge.remote)
        self.inject: deque[Injection] = deque()
        self.tick = 0
        self._hold = 0
        self._control = b""
        self._running = True

    def state_packet(self) -> bytes:
        pad = np.zeros(20 - N)
        s = self.state
        return p.encode_low_state(p.LowStateFields(
            motor_mode=np.full(20, p.MODE_SERVO, dtype=np.uint8), q=np.concatenate([s["q"], pad]),
            dq=np.concatenate([s["dq"], pad]), ddq=np.zeros(20), tau_est=np.concatenate([s["tau_est"], pad]),
            temperature=np.full(20, 35, dtype=np.int8), quaternion=s["quaternion"], gyroscope=np.zeros(3),
            accelerometer=np.array([0.0, 0.0, 9.81]), rpy=np.zeros(3), foot_force=np.full(4, 31.0),
            foot_force_est=np.full(4, 31.0), tick=self.tick, wireless_remote=self.remote,
        ))

    def _log(self, kind: bytes, arrival: float, payload: bytes = b"") -> None:
        os.write(self.log_fd, _RECORD.pack(kind, arrival, len(payload)) + payload)

    def _read(self) -> tuple[bytes, tuple, float]:
        """One datagram, its sender and its arrival time (monotonic clock); raises BlockingIOError when none."""
        packet, ancillary, _, peer = self.sock.recvmsg(4096, socket.CMSG_SPACE(_TIMESPEC.size))
        now, now_ns = time.monotonic(), time.time_ns()
        arrival = now
        for level, kind, data in ancillary:
            if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
                sec, nsec = _TIMESPEC.unpack_from(data)
                arrival = now - max(now_ns - (sec * 1_000_000_000 + nsec), 0) * 1e-9
        self._log(COMMAND, arrival, packet)
        self.tick += 2
        return packet, peer, arrival

    def _obey(self) -> None:
        """Apply the control messages that have come (length-prefixed pickles)."""
        chunk = os.read(self.control_fd, 65536)
        if not chunk:  # the test process is gone
            self._running = False
            return
        self._control += chunk
        while len(self._control) >= 4:
            size = int.from_bytes(self._control[:4], "little")
            if len(self._control) < 4 + size:
                break
            name, value = pickle.loads(self._control[4: 4 + size])
            self._control = self._control[4 + size:]
            if name == "inject":
                self.inject.append(value)
            elif name == "replying":
                self.replying = bool(value)
            elif name == "remote":
                self.remote = bytes(value)
            elif name == "stop":
                self._running = False
            else:
                self.state[name][:] = value

    def serve(self) -> None:
        while self._running:
            ready, _, _ = select.select([self.sock, self.control_fd], [], [], 1.0)
            if self.control_fd in ready:
                self._obey()
            if self.sock in ready:
                self._answer_all()

    def _answer_all(self) -> None:
        while True:
            try:
                _, peer, arrival = self._read()
            except BlockingIOError:
                return
            if not self.replying:
                continue
            if self._hold:
                self._hold -= 1
            elif self.inject:
                packet = self.inject.popleft()
                self.sock.sendto(packet(self.state_packet()) if callable(packet) else packet, peer)
                self._log(INJECTED, arrival)
                self._let_the_bridge_read_it()
            else:
                self.sock.sendto(self.state_packet(), peer)

    def _let_the_bridge_read_it(self) -> None:
        """Keep every other reply back until the bridge has read the packet just sent.

        The SDK's Recv() consumes every datagram queued and reports only the newest: a reply that follows an
        injected packet before the bridge's next read hides it from the bridge's counters. The bridge reads at
        the start of each cycle and sends after, so the second LowCmd it sends after this packet comes from a
        cycle that read it. LowCmds queued here now were sent before it: drain them (logged, unanswered), then
        leave the next INJECT_HOLD unanswered (one more than needed, for loopback delivery). Exact without
        /joint_commands: an express cycle sends without reading.
        """
        try:
            while True:
                self._read()
        except BlockingIOError:
            pass
        self._hold = INJECT_HOLD


def _serve(argv: list[str]) -> None:
    """The fake's process: `port log_path priority`; says 'ready' on stdout once bound."""
    port, log_path, priority = int(argv[0]), argv[1], int(argv[2])
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as exc:
            print(f"fake Go1: normal scheduling ({exc})", file=sys.stderr)
    log_fd = os.open(log_path, os.O_WRONLY | os.O_APPEND)
    robot = _FakeRobot(port, log_fd, sys.stdin.fileno())
    print("ready", flush=True)
    robot.serve()


class FakeGo1:
    """The test's handle on a fake Go1 process on `port`.

    `set(q=..., dq=..., tau_est=..., quaternion=...)` changes the state it reports, `set_remote(raw)` the remote it
    carries; `replying = False` drops its replies; `inject(packet)` sends a packet (bytes, or a
    FlipBit/Resize/Reseal of the state of then) instead of the next reply, each alone (nothing else reaches the
    bridge before it has read it).

    `commands` holds (arrival time, command) of every LowCmd that decoded: the time the kernel queued the
    datagram at the fake, on time.monotonic()'s clock, not the time this process got round to reading the log.
    """

    def __init__(self, port: int, realtime_priority: int = 0) -> None:
        self.port, self.realtime_priority = port, realtime_priority
        self.commands: deque[tuple[float, p.MotorCommands]] = deque(maxlen=50_000)
        self.undecodable = 0
        self._replying = True
        self._queued = self._injected = 0
        fd, self._log_path = tempfile.mkstemp(prefix="fake_go1_", suffix=".log")
        os.close(fd)
        self._proc: subprocess.Popen | None = None
        self._halt = threading.Event()
        self._reader = threading.Thread(target=self._follow_log, name="fake_go1_log", daemon=True)

    def start(self) -> None:
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
        self._proc = subprocess.Popen(
            [sys.executable, "-c", "import sys, fake_go1; fake_go1._serve(sys.argv[1:])", str(self.port),
             self._log_path, str(self.realtime_priority)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
        line = self._proc.stdout.readline()
        if line.strip() != b"ready":
            raise RuntimeError(f"fake Go1 did not start: {line!r} {self._proc.stderr.read()!r}")
        self._reader.start()

    def _send(self, name: str, value: object) -> None:
        message = pickle.dumps((name, value))
        self._proc.stdin.write(len(message).to_bytes(4, "little") + message)
        self._proc.stdin.flush()

    def set(self, **state: float | np.ndarray) -> None:
        for name, value in state.items():
            if name not in STATE_FIELDS:
                raise KeyError(f"{name}: the fake Go1 reports {STATE_FIELDS}")
            self._send(name, np.asarray(value, dtype=float))

    def set_remote(self, raw: bytes) -> None:
        """The 40 wirelessRemote bytes every LowState carries from now on (go1_hw_bridge.remote.encode)."""
        self._send("remote", bytes(raw))

    @property
    def replying(self) -> bool:
        return self._replying

    @replying.setter
    def replying(self, value: bool) -> None:
        self._replying = bool(value)
        self._send("replying", self._replying)

    def inject(self, packet: Injection) -> None:
        self._queued += 1
        self._send("inject", packet)

    def wait_injected(self, timeout: float = 10.0) -> None:
        """Until every packet given to inject() has been sent to the bridge."""
        deadline = time.monotonic() + timeout
        while self._injected < self._queued:
            if time.monotonic() > deadline:
                raise TimeoutError(f"{self._queued - self._injected} of {self._queued} packets not injected")
            time.sleep(0.01)

    def _follow_log(self) -> None:
        buffer = b""
        with open(self._log_path, "rb") as log:
            while not self._halt.is_set():
                chunk = log.read(1 << 16)
                if not chunk:
                    time.sleep(0.002)
                    continue
                buffer += chunk
                while len(buffer) >= _RECORD.size:
                    kind, arrival, size = _RECORD.unpack_from(buffer)
                    if len(buffer) < _RECORD.size + size:
                        break
                    payload = buffer[_RECORD.size: _RECORD.size + size]
                    buffer = buffer[_RECORD.size + size:]
                    if kind == INJECTED:
                        self._injected += 1
                        continue
                    try:
                        self.commands.append((arrival, p.decode_low_cmd(payload)))
                    except ProtocolError:
                        self.undecodable += 1

    def wait_for_commands(self, timeout: float = 20.0) -> None:
        start = time.monotonic()
        while not self.commands:
            if time.monotonic() - start > timeout:
                raise TimeoutError("the bridge sent no LowCmd")
            time.sleep(0.05)

    def since(self, t0: float) -> list[tuple[float, p.MotorCommands]]:
        """The LowCmds read so far that arrived at or after `t0`."""
        commands = list(self.commands)
        return commands[bisect.bisect_left(commands, t0, key=lambda tc: tc[0]):]

    def wait_until(self, t: float, timeout: float = 10.0) -> None:
        """Until the LowCmds that arrived up to `t` have been read (one that arrived at or after it)."""
        deadline = time.monotonic() + timeout
        while not self.commands or self.commands[-1][0] < t:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no LowCmd read that arrived after t={t:.3f} within {timeout} s")
            time.sleep(0.01)

    def first_since(self, t0: float, predicate: Callable[[p.MotorCommands], bool],
                    timeout: float = 10.0) -> float:
        """Arrival time of the first LowCmd at or after `t0` for which `predicate` holds, waiting for it."""
        deadline = time.monotonic() + timeout
        while True:
            hit = next((t for t, c in self.since(t0) if predicate(c)), None)
            if hit is not None:
                return hit
            if time.monotonic() > deadline:
                raise TimeoutError(f"no such LowCmd within {timeout} s ({len(self.since(t0))} read since t0)")
            time.sleep(0.01)

    def close(self) -> None:
        """Stop the fake (its stderr must be empty: a traceback there fails the test) and its log."""
        errors = b""
        if self._proc is not None:
            try:
                self._send("stop", None)
            except (BrokenPipeError, ValueError):
                pass
            try:
                _, errors = self._proc.communicate(timeout=10.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                _, errors = self._proc.communicate()
        self._halt.set()
        if self._reader.is_alive():
            self._reader.join(5.0)
        os.unlink(self._log_path)
        assert b"Traceback" not in errors, errors.decode(errors="replace")
