"""The 500 Hz low-level loop: absolute deadlines on its own thread, timing statistics. No ROS.

Deadlines are `t0 + k * period`, never "sleep a period after the work" (which drifts). The thread sleeps until
`spin_s` before the deadline and busy-waits the rest: Linux wakes a sleeping thread some 50-100 us late (more on
a loaded machine), the spin takes that out at a measured CPU cost (`cpu_fraction`). A cycle that ends past the
next deadline is an overrun; when the loop falls more than a period behind it skips the missed deadlines (it
never bursts to catch up), counting them.

Between deadlines a new /joint_commands message is sent at once ("express" cycle, `express()`), on the thread
that received it, under the lock that serializes cycles: the policy's command then reaches the robot when its
callback runs instead of waiting up to a period. It is not handed to the loop thread: measured on 2 busy cores,
waking that thread (an Event, then the GIL) took 1-4 ms, so that about half the commands went out with the next
deadline instead (benchmarks/hw_bridge.json). Express cycles keep the deadline schedule and are not in the period
statistics.

Express cycles are at least `min(period, LOWLEVEL_DT)` apart: a flood of commands costs the loop its callbacks, not
its schedule, and never makes it send faster than twice the 500 Hz rate (the node also takes commands at most at
the loop's rate: hw_bridge_node.COMMAND_TAKE_GAP).

One cycle: receive the newest robot state, pass it through the plausibility gate (impaired_loco.plausibility,
the same for every transport: a refused state is neither published nor used, and per its cause damps) and
publish it (a few tens of microseconds, so that ROS sees the state at once), ask the supervisor for the targets
(watchdogs, safety layer), send them. An express cycle only does the last two. Transient transport errors are
counted and the loop goes on (those marked `damps` also damp); any other exception in a cycle is counted,
reported and answered with damping that only an operator leaves: the loop thread never dies while the bridge
runs, and never resumes on its own what it was doing when the error came.
"""

from __future__ import annotations

import math
import os
import threading
import time
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets
from impaired_loco.plausibility import StateGate
from impaired_loco.rolling_stats import RollingStats
from impaired_loco.threads import for_each_thread

from go1_hw_bridge.errors import TransientError
from go1_hw_bridge.signals import RobotState
from go1_hw_bridge.supervisor import Supervisor


SHUTDOWN_DAMPING_CYCLES: int = 10  # damping commands sent when the loop stops


class Transport(Protocol):
    """What the loop needs from a transport (udp, can)."""

    counters: Counter[str]

    def receive(self, now: float) -> RobotState | None:
        """The newest valid state received since the last call, or None. Raises TransientError subclasses."""

    def send(self, targets: JointTargets) -> None:
        """Send one command. Raises TransientError subclasses."""

    def close(self) -> None: ...


@dataclass(frozen=True)
class LoopConfig:
    rate_hz: float = 1.0 / spec.LOWLEVEL_DT  # 500 Hz
    spin_s: float = 0.0002  # s busy-waited before each deadline; 0 = sleep only
    send_on_command: bool = True  # express cycle when a /joint_commands message arrives
    stats_window: int = 2500  # cycles in the timing statistics (5 s at 500 Hz)
    realtime_priority: int = 0  # SCHED_FIFO priority of every thread of the process; 0 = normal scheduling
    cpu: int = -1  # pin every thread of the process to this CPU (isolated on the robot); -1 = any CPU
    state_topics_rate: float = 50.0  # Hz of /joint_states, /imu/data, /foot_contacts; 0 = every state (/low_state is)

    def problems(self) -> list[str]:
        out = []
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 2000.0):
            out.append(f"rate_hz must be in [1, 2000], got {self.rate_hz}")
        elif not (math.isfinite(self.spin_s) and 0.0 <= self.spin_s < 0.5 / self.rate_hz):
            out.append(f"spin_s must be in [0, half a period), got {self.spin_s}")
        if self.stats_window < 10:
            out.append(f"stats_window must be >= 10, got {self.stats_window}")
        if not (math.isfinite(self.state_topics_rate) and self.state_topics_rate >= 0.0):
            out.append(f"state_topics_rate must be >= 0 Hz (0 = every state), got {self.state_topics_rate}")
        if not 0 <= self.realtime_priority <= 99:
            out.append(f"realtime_priority must be 0 (off) .. 99, got {self.realtime_priority}")
        cpus = os.cpu_count() or 1
        if not -1 <= self.cpu < cpus:
            out.append(f"cpu must be -1 (any) or a CPU of this computer, 0 .. {cpus - 1}, got {self.cpu}")
        return out


def set_realtime_priority(priority: int, loop_thread: int | None = None) -> str | None:
    """SCHED_FIFO `priority` for every thread of this process, one more for `loop_thread`; None on success, else
    why not.

    Every thread, not only the loop's: a real-time loop thread waiting for the GIL held by a normal thread that
    the kernel has preempted would gain nothing (priority inversion). The loop one above the rest when the process
    is pinned to one core: at equal FIFO priority a thread runs until it blocks, and the loop's deadline would wait
    for the executor thread's whole callback (period jitter p99 1.3 ms); one above, it preempts and waits at most
    the GIL's switch interval (0.43 ms). On two cores the boost only cost the express cycle (command -> packet
    p50 0.47 -> 1.0 ms), so it is not given there.
    Needs CAP_SYS_NICE or an rtprio limit.
    """
    return for_each_thread(lambda tid: os.sched_setscheduler(
        tid, os.SCHED_FIFO, os.sched_param(min(priority + 1, 99) if tid == loop_thread else priority)))


def set_cpu_affinity(cpu: int) -> str | None:
    """Pin every thread of this process to `cpu`; None on success, else why not.

    Every thread, for the reason of set_realtime_priority: the loop needs the GIL from the executor thread that
    runs the express cycle, and both should wait for nobody else's work on that core.
    """
    return for_each_thread(lambda tid: os.sched_setaffinity(tid, {cpu}))


class DeadlineClock:
    """Absolute-deadline pacing: sleeps until `spin_s` before each deadline, then busy-waits the rest."""

    def __init__(self, period: float, spin_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.period, self.spin_s, self._clock = period, spin_s, clock
        self.next_deadline = clock() + period
        self.overruns = 0
        self.skipped = 0

    def wait(self, stop: threading.Event) -> tuple[float, float] | None:
        """Block until the next deadline: (deadline, time woken), or None as soon as `stop` is set."""
        deadline = self.next_deadline
        remaining = deadline - self._clock() - self.spin_s
        if (remaining > 0.0 and stop.wait(remaining)) or stop.is_set():
            return None
        now = self._clock()
        while now < deadline:  # final spin: at most spin_s plus the wake-up latency of the wait above
            now = self._clock()
        self.next_deadline = deadline + self.period
        return deadline, now

    def end_cycle(self) -> None:
        """Account for the work done since the deadline: overrun, and skipping if a period or more behind."""
        late = self._clock() - self.next_deadline
        if late > 0.0:
            self.overruns += 1
            missed = math.floor(late / self.period) + 1 if late >= self.period else 0
            if missed:
                self.skipped += missed
                self.next_deadline += missed * self.period


class LowLevelLoop:
    """Runs `transport` + `supervisor` at `config.rate_hz` on a thread; `publish(state)` for each state read."""

    def __init__(
        self,
        transport: Transport,
        supervisor: Supervisor,
        publish: Callable[[RobotState], None],
        config: LoopConfig,
        on_error: Callable[[str], None] = lambda text: None,
        clock: Callable[[], float] = time.monotonic,
        gate: StateGate | None = None,
    ) -> None:
        problems = config.problems()
        if problems:
            raise ValueError("; ".join(problems))
        self.transport, self.supervisor, self._publish, self.config = transport, supervisor, publish, config
        self._on_error, self._clock = on_error, clock
        self.clock = DeadlineClock(1.0 / config.rate_hz, config.spin_s, clock)
        self.counters: Counter[str] = Counter()
        self.periods = RollingStats(config.stats_window)
        self.lateness = RollingStats(config.stats_window)
        self.state_latency = RollingStats(config.stats_window)
        self.command_latency = RollingStats(config.stats_window)
        self.cycle_time = RollingStats(config.stats_window)
        self.send_gaps = RollingStats(config.stats_window)  # s between successive commands sent, express ones included
        self._last_send: float | None = None
        self.last_error = ""
        self.gate = gate or StateGate()
        self.last_state: RobotState | None = None  # the newest plausible state (diagnostics)
        self.last_refusal = ""  # why the newest refused state was refused
        self._express_gap = min(1.0 / config.rate_hz, spec.LOWLEVEL_DT)
        self._last_express = -math.inf
        self._stop = threading.Event()
        self._cycle_lock = threading.Lock()  # one cycle at a time: the loop thread's or an express one
        self._thread = threading.Thread(target=self._run, name="go1_lowlevel_loop", daemon=True)
        self._sent_seq: int | None = None
        self._last_wake: float | None = None
        self._cpu0 = self._wall0 = 0.0
        self._cpu = 0.0

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 1.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)

    @property
    def native_id(self) -> int | None:
        """The loop thread's kernel id once started (for its scheduling priority)."""
        return self._thread.native_id

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def express(self) -> None:
        """A new command is waiting: send it now, on this thread (when `send_on_command` and the loop runs)."""
        if not self.config.send_on_command or not self.alive or self._stop.is_set():
            return
        with self._cycle_lock:
            now = self._clock()
            if self.supervisor.command_seq == self._sent_seq or now - self._last_express < self._express_gap:
                return  # already sent, or an express cycle just ran: the next deadline sends the newest
            self._last_express = now
            self.counters["express_cycles"] += 1
            self._cycle(now, on_deadline=False)

    def _run(self) -> None:
        self._cpu0, self._wall0 = time.thread_time(), self._clock()
        self.clock.next_deadline = self._clock() + self.clock.period
        while not self._stop.is_set():
            woken = self.clock.wait(self._stop)
            if woken is None:
                break
            deadline, woke = woken
            if self._last_wake is not None:
                self.periods.add(woke - self._last_wake)
            self._last_wake = woke
            self.lateness.add(woke - deadline)
            with self._cycle_lock:
                self.counters["cycles"] += 1
                self._cycle(woke, on_deadline=True)
            self.cycle_time.add(self._clock() - woke)
            self.clock.end_cycle()
            self._cpu = time.thread_time() - self._cpu0
        # Leave the robot in damping, not holding the last command: the Go1 board keeps applying what it got.
        for _ in range(SHUTDOWN_DAMPING_CYCLES):
            with self._cycle_lock:
                self._send_damping()
            time.sleep(self.clock.period)

    def _cycle(self, now: float, on_deadline: bool) -> None:
        try:
            state = None
            if on_deadline:  # an express cycle only sends the new command; the next deadline reads the robot
                state = self._plausible(self._receive(now))
                if state is not None:
                    t_read = self._clock()
                    self._publish(state)
                    self.state_latency.add(self._clock() - t_read)
            out = self.supervisor.step(self._clock(), state)
            self._send(out.targets)
            if out.command_seq is not None and out.command_seq != self._sent_seq:
                self._sent_seq = out.command_seq
                self.command_latency.add(self._clock() - out.command_time)
        except Exception as err:  # noqa: BLE001 - the loop must outlive any bug; damping is the answer
            self.counters["internal_errors"] += 1
            self.last_error = f"{type(err).__name__}: {err}"
            self._on_error(traceback.format_exc())
            self._send_damping()
            try:
                self.supervisor.trip("loop_errors", f"low-level loop error: {self.last_error}")
            except Exception as trip_err:  # noqa: BLE001 - damping was sent; the next cycle tries again
                self.last_error += f"; and recording it: {trip_err}"

    def _plausible(self, state: RobotState | None) -> RobotState | None:
        if state is None:
            return None
        finding = state.implausible(self.gate)
        if finding is None:
            self.last_state = state
            return state
        self.counters["invalid_state"] += 1
        self.counters[f"invalid_{finding.cause}"] += 1
        self.last_refusal = f"robot state refused: {finding.message}"
        if finding.damp:
            self.supervisor.trip("implausible_state_trips", self.last_refusal + ": damping")
        return None

    def _send_damping(self) -> None:
        try:
            self._send(JointTargets.damping())
        except Exception as err:  # noqa: BLE001 - a transport that cannot even send damping is counted
            self.counters["internal_errors"] += 1
            self.last_error = f"sending damping: {type(err).__name__}: {err}"

    def _receive(self, now: float) -> RobotState | None:
        try:
            return self.transport.receive(now)
        except TransientError as err:
            self.transport.counters[err.counter] += 1
            if err.damps:
                self.gate.forget()
                self.supervisor.trip(f"{err.counter}_trips", f"{err}")
            return None

    def _send(self, targets: JointTargets) -> None:
        now = self._clock()
        if self._last_send is not None:
            self.send_gaps.add(now - self._last_send)
        self._last_send = now
        try:
            self.transport.send(targets)
        except TransientError as err:
            self.transport.counters[err.counter] += 1

    def stats(self) -> dict[str, float]:
        """Timing over the last `stats_window` cycles (seconds, except rate and CPU)."""
        periods = self.periods.values()
        jitter = np.abs(periods - self.clock.period)
        wall = self._clock() - self._wall0
        return {
            "rate_hz": float(1.0 / periods.mean()) if periods.size else math.nan,
            "period_jitter_p99": float(np.percentile(jitter, 99)) if periods.size else math.nan,
            "period_jitter_max": float(jitter.max()) if periods.size else math.nan,
            "lateness_p99": self.lateness.percentile(99),
            "cycle_time_p99": self.cycle_time.percentile(99),
            "state_latency_p50": self.state_latency.percentile(50),
            "state_latency_p99": self.state_latency.percentile(99),
            "command_latency_p50": self.command_latency.percentile(50),
            "command_latency_p99": self.command_latency.percentile(99),
            "overruns": float(self.clock.overruns),
            "skipped_cycles": float(self.clock.skipped),
            "send_gap_p99": self.send_gaps.percentile(99),
            "send_gap_max": float(self.send_gaps.values().max()) if self.send_gaps.values().size else math.nan,
            "cpu_fraction": self._cpu / wall if wall > 0.0 else math.nan,
        }
