"""Start the stack's executables as processes and stop them cleanly; free of rclpy (used by cli, demo, tests).

What `ros2 run` and `ros2 launch` do on a full install, for the pip world: find an executable where colcon
installed it (`<prefix>/lib/<package>/<executable>`, looked up with ament_index), pass parameter files and
`-p` overrides as `--ros-args`, and on the way out send SIGINT, then SIGTERM, then SIGKILL, each after a
timeout, to the process group of every child, so that no process outlives the run.
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_prefix, get_package_share_directory

# SCHED_FIFO priority the demo, benchmark and tests give the sim bridge and the policy node when the machine
# allows it: low among real-time priorities (kernel threads keep theirs), above every normal process, so a
# training job on the same cores cannot delay the 250 Hz physics or the 50 Hz policy step.
REALTIME_PRIORITY = 10
SIGINT_TIMEOUT = 5.0  # s for a node to shut down on Ctrl-C (the recorder closes its bag in that time)
SIGTERM_TIMEOUT = 3.0  # s after SIGTERM before SIGKILL


class LaunchError(RuntimeError):
    """An executable or config file is not installed; the message says what to build."""


def executable_path(package: str, executable: str) -> Path:
    """Where `ros2 run <package> <executable>` would find the executable."""
    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise LaunchError(
            f"package '{package}' is not installed; build the workspace (make setup) and "
            "source scripts/env.sh (or ros2_ws/install/setup.bash)"
        ) from None
    path = prefix / "lib" / package / executable
    if not os.access(path, os.X_OK):
        raise LaunchError(f"{package} has no executable '{executable}' at {path}; rebuild the workspace (make setup)")
    return path


def config_path(package: str, filename: str) -> Path:
    """An installed parameter file, `<share>/<package>/config/<filename>`."""
    try:
        path = Path(get_package_share_directory(package)) / "config" / filename
    except PackageNotFoundError:
        raise LaunchError(f"package '{package}' is not installed; build the workspace (make setup)") from None
    if not path.is_file():
        raise LaunchError(f"{package} has no parameter file {path}; rebuild the workspace (make setup)")
    return path


def format_param(value: object) -> str:
    """A `-p name:=value` value as ROS parses it (YAML): booleans lower case, strings as they are."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


@dataclass(frozen=True)
class NodeSpec:
    """One executable to run, as `ros2 run package executable --ros-args --params-file ... -p ...` would."""

    package: str
    executable: str
    params_file: str | None = None  # file name under the package's config/, e.g. "policy_node.yaml"
    params: Mapping[str, object] = field(default_factory=dict)
    extra_args: tuple[str, ...] = ()  # before --ros-args
    realtime_priority: int = 0  # > 0: run under `chrt --fifo` at this priority (see realtime_available)

    @property
    def name(self) -> str:
        return self.executable

    def command(self) -> list[str]:
        cmd = [str(executable_path(self.package, self.executable)), *self.extra_args]
        if self.realtime_priority > 0:
            cmd = ["chrt", "--fifo", str(self.realtime_priority), *cmd]
        ros_args: list[str] = []
        if self.params_file:
            ros_args += ["--params-file", str(config_path(self.package, self.params_file))]
        for key, value in self.params.items():
            ros_args += ["-p", f"{key}:={format_param(value)}"]
        return cmd + (["--ros-args", *ros_args] if ros_args else [])


def realtime_available() -> bool:
    """Whether this user may start SCHED_FIFO processes (root, CAP_SYS_NICE, or an rtprio limit)."""
    try:
        return subprocess.run(["chrt", "--fifo", "1", "true"], capture_output=True, timeout=5).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


# Fast DDS profile of this host-only discovery over UDP alone (the file says why: no shared-memory transport).
LOCALHOST_UDP_PROFILE = ("impaired_loco_ros", "fastdds_localhost_udp.xml")


def localhost_discovery(env: Mapping[str, str]) -> dict[str, str]:
    """The variables that keep a node's discovery on this host. With Fast DDS (the Jazzy default) that is the
    project's UDP-only profile: rmw_fastrtps's LOCALHOST mode always adds the shared-memory transport, whose
    discovery of a newcomer stalls the node's sends for about 0.33 s. Other middlewares get LOCALHOST.

    For the environment of a process still to start: Fast DDS reads the profile file with a process's first
    participant only, so a process that has already made one (a test's or benchmark's own client) and then sets
    these gets Fast DDS's defaults, multicast included. Such in-process clients keep LOCALHOST."""
    if env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") not in ("rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp"):
        return {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    return {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT",
            "FASTRTPS_DEFAULT_PROFILES_FILE": str(config_path(*LOCALHOST_UDP_PROFILE))}


def domains_in_use() -> set[int]:
    """ROS domains some DDS participant on this host has bound a UDP port of (RTPS: 7400 + 250 domain + offset)."""
    ports = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        ports.update(int(line.split()[1].rsplit(":", 1)[1], 16) for line in lines)
    return {(port - 7400) // 250 for port in ports if port >= 7400}


def free_domain_id() -> int:
    """A random ROS_DOMAIN_ID in 1..100 (0 is everybody's default, and above 101 the DDS port numbers overflow on
    Linux) that no participant on this host uses now: test runs and demos beside each other on one machine met in
    one domain, and a probe counted two bridges' /low_state. It may still be taken right after the check."""
    used = domains_in_use()
    return random.choice([d for d in range(1, 101) if d not in used] or range(1, 101))


def isolated_env(domain_id: int | None = None, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment for a private ROS graph: a free ROS_DOMAIN_ID and discovery on this host only."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(free_domain_id() if domain_id is None else domain_id)
    env.update(localhost_discovery(env))
    env["ROS_PYTHON_CHECK_FIELDS"] = "1"  # a wrong-length array is refused at publish (rclpy skips the check by default)
    return env


@dataclass
class Running:
    spec_name: str
    process: subprocess.Popen
    log_path: Path | None


class ProcessGroup:
    """Children started together and stopped together (a context manager that always stops them)."""

    def __init__(self, env: Mapping[str, str] | None = None, log_dir: Path | None = None) -> None:
        self.env = dict(os.environ if env is None else env)
        self.log_dir = log_dir
        self.running: list[Running] = []

    def start(self, spec: NodeSpec | list[str], name: str | None = None) -> Running:
        """Start one child in its own process group; its output goes to `<log_dir>/<name>.log` or is inherited."""
        cmd = spec.command() if isinstance(spec, NodeSpec) else list(spec)
        name = name or (spec.name if isinstance(spec, NodeSpec) else Path(cmd[0]).name)
        log_path = None
        stdout = None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            log_path = self.log_dir / f"{name}.log"
            stdout = log_path.open("w")
        # A new session: the terminal's Ctrl-C reaches only us, and we stop the children in order. It also
        # lets the stop signals reach any grandchild through the group.
        proc = subprocess.Popen(cmd, env=self.env, stdout=stdout, stderr=subprocess.STDOUT if stdout else None,
                                stdin=subprocess.DEVNULL, start_new_session=True)
        if stdout is not None:
            stdout.close()
        entry = Running(name, proc, log_path)
        self.running.append(entry)
        return entry

    def exited(self) -> list[Running]:
        """Children that have already exited (a node that died at start-up, say)."""
        return [r for r in self.running if r.process.poll() is not None]

    def failure(self) -> str | None:
        """The first child that exited, its code and last log lines; None while all of them run."""
        dead = self.exited()
        if not dead:
            return None
        return f"{dead[0].spec_name} exited with code {dead[0].process.returncode}:\n{log_tail(dead[0])}"

    def stop(self, names: Iterable[str] | None = None) -> dict[str, int]:
        """Stop children (all, or those named, in that order): SIGINT, then SIGTERM, then SIGKILL.

        Returns name -> exit code (negative: killed by that signal).
        """
        chosen = self.running if names is None else [r for n in names for r in self.running if r.spec_name == n]
        with _signals_held():
            self._stop(chosen)
        codes = {r.spec_name: r.process.returncode for r in chosen}
        self.running = [r for r in self.running if r not in chosen]
        return codes

    @staticmethod
    def _stop(chosen: list[Running]) -> None:
        steps = ((signal.SIGINT, SIGINT_TIMEOUT), (signal.SIGTERM, SIGTERM_TIMEOUT), (signal.SIGKILL, None))
        for sig, timeout in steps:
            alive = [r for r in chosen if r.process.poll() is None]
            if not alive:
                break
            for r in alive:
                _signal_group(r.process, sig)
            deadline = time.monotonic() + (timeout if timeout is not None else SIGTERM_TIMEOUT)
            for r in alive:
                try:
                    r.process.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        for r in chosen:
            # The group may still hold a grandchild after the leader exited: make sure it is gone too.
            _signal_group(r.process, signal.SIGKILL)

    def __enter__(self) -> "ProcessGroup":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


@contextlib.contextmanager
def _signals_held():
    """Ignore SIGINT/SIGTERM while children are being stopped: a second Ctrl-C must not abandon them (the
    stop itself escalates to SIGKILL within SIGINT_TIMEOUT + SIGTERM_TIMEOUT)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def _signal_group(proc: subprocess.Popen, sig: signal.Signals) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass  # already gone


def log_tail(entry: Running, lines: int = 15) -> str:
    """The last lines a child wrote, to show why it exited."""
    if entry.log_path is None or not entry.log_path.is_file():
        return ""
    return "\n".join(entry.log_path.read_text(errors="replace").splitlines()[-lines:])
