"""The deployment files read as the robot runs them, without a Docker engine: compose's robot profile loads the
commissioning parameters and they reach the bridge's configuration; every container discovers over UDP alone;
the build context leaves out what git ignores, for the classic builder as for BuildKit; the sim service starts
where the host refuses real-time priority.

Compose's ${VAR:-default} / ${VAR-default} are filled in here as compose does; its paths are relative to the
image's working directory /opt/impaired_loco, which is the repository root here (the workspace's install is where
the image's colcon build puts it, ros2_ws/install).
"""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from go1_hw_bridge import settings
from impaired_loco_bringup import cli
from impaired_loco_bringup.processes import LOCALHOST_UDP_PROFILE, config_path, isolated_env
from impaired_loco_ros.parameters import dotted_names

ROOT = Path(__file__).resolve().parent.parent
COMPOSE = ROOT / "docker" / "compose.yaml"
ENTRYPOINT = ROOT / "docker" / "entrypoint.sh"
IMAGE_ROOT = "/opt/impaired_loco"  # compose's working_dir, where the Dockerfile copies the repository
REAL_GO1 = ROOT / "ros2_ws" / "src" / "go1_hw_bridge" / "config" / "hw_bridge_real_go1.yaml"
LAUNCH_FILES = sorted((ROOT / "ros2_ws" / "src").glob("*/launch/*.launch.py"))


def interpolate(value: str, env: dict[str, str]) -> str:
    """Compose's ${VAR:-default} (unset or empty) and ${VAR-default} (unset only)."""
    def one(m: re.Match) -> str:
        name, colon, default = m[1], m[2], m[3] or ""
        if colon == ":-":
            return env.get(name) or default
        return env[name] if name in env else default
    return re.sub(r"\$\{(\w+)(?:(:?-)([^}]*))?\}", one, value)


def services(env: dict[str, str] | None = None) -> dict[str, dict]:
    """compose.yaml's services with the variables filled in from `env` (the shell that runs compose)."""
    env = env or {}
    out = {}
    for name, service in yaml.safe_load(COMPOSE.read_text())["services"].items():
        out[name] = {
            "command": [interpolate(str(a), env) for a in service["command"]],
            "environment": {k: interpolate(str(v), env) for k, v in service["environment"].items()},
            "working_dir": service["working_dir"],
        }
    return out


def resolved_bridge_parameters(command: list[str]) -> dict:
    """The hardware bridge's parameters from its command line, resolved as the node resolves them: rcl parses the
    --ros-args (parameter files in order, then -p), and the node declares every name of go1_hw_bridge.settings
    with its default and reads the values back (hw_bridge_node.HwBridgeNode.__init__)."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(args=command, context=context, domain_id=random.randint(1, 100))
    try:
        node = rclpy.create_node("hw_bridge", context=context)
        for name, default in settings.defaults().items():
            node.declare_parameter(name, default)
        values = {name: node.get_parameter(name).value for name in settings.defaults()}
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return values


# --- the robot profile ------------------------------------------------------------------------------------------
def test_compose_hw_bridge_loads_the_commissioning_file_over_the_defaults():
    command = services()["hw_bridge"]["command"]
    files = [command[i + 1] for i, a in enumerate(command) if a == "--params-file"]
    share = "ros2_ws/install/go1_hw_bridge/share/go1_hw_bridge/config"
    assert files == [f"{share}/hw_bridge.yaml", f"{share}/hw_bridge_real_go1.yaml"]
    for f in files:
        assert (ROOT / f).resolve().is_file(), f


@pytest.mark.integration
def test_the_commissioning_values_reach_the_bridge_started_by_compose(monkeypatch):
    """Every value of hw_bridge_real_go1.yaml is what the node runs with (compose's -p overrides, at their
    defaults, agree with it), and the config it builds is valid on a Go1 computer (4 cores)."""
    monkeypatch.chdir(ROOT)  # compose's working_dir
    monkeypatch.setattr(settings.LoopConfig.__module__ + ".os.cpu_count", lambda: 4)
    values = resolved_bridge_parameters(services()["hw_bridge"]["command"])
    overlay = dotted_names(yaml.safe_load(REAL_GO1.read_text())["hw_bridge"]["ros__parameters"])
    assert {k: values[k] for k in overlay} == overlay
    config = settings.from_parameters(values)
    assert config.safety.power_protect_factor == 1 and config.safety.torque_limit_scale == 0.3
    assert config.loop.cpu == 3 and config.loop.realtime_priority == 80
    # compose's variables still win over the file (-p after the parameter files), step by step.
    raised = resolved_bridge_parameters(services({"TORQUE_LIMIT_SCALE": "0.5"})["hw_bridge"]["command"])
    assert raised["safety.torque_limit_scale"] == 0.5 and raised["safety.power_protect_factor"] == 1


def test_every_documented_or_launched_bridge_command_loads_the_commissioning_file():
    """No other way of starting hw_bridge_node on the robot runs it with the emulator's defaults: the commands
    docs/real_go1.md gives, any launch file that starts it, and the CLI (whose bringups are simulated)."""
    docs = (ROOT / "docs" / "real_go1.md").read_text().replace("\\\n", " ")  # continuation lines joined
    documented = re.findall(r"(?:ros2 run go1_hw_bridge hw_bridge_node|-m go1_hw_bridge.hw_bridge_node)[^\n]*", docs)
    robot = [c for c in documented if "127.0.0.1" not in c]  # not the emulator's
    assert robot, "docs/real_go1.md has no bridge command line for the robot"
    for command in robot:
        assert re.search(r"hw_bridge\.yaml.*hw_bridge_real_go1\.yaml", command, re.S), command
    for path in LAUNCH_FILES:
        text = path.read_text()
        if re.search(r"executable\s*=\s*[\"']hw_bridge_node", text):
            assert "hw_bridge_real_go1.yaml" in text, path.name
    args = cli.parser().parse_args(["bringup"])
    specs = cli.bringup_specs(args) + cli.joy_specs(cli.parser().parse_args(["joy"]))
    assert "hw_bridge_node" not in {s.executable for s in specs}


# --- discovery --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("shell", [{}, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}],
                         ids=["clean shell", "shell with LOCALHOST exported"])
def test_every_container_discovers_over_the_udp_only_profile(shell):
    """What processes.localhost_discovery gives the launcher's nodes (Fast DDS, the Jazzy default), whatever the
    operator's shell exports: LOCALHOST would add the shared-memory transport that stalls a node ~0.33 s."""
    profile = str(config_path(*LOCALHOST_UDP_PROFILE))
    for name, service in services(shell).items():
        env = service["environment"]
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT", name
        path = env["FASTRTPS_DEFAULT_PROFILES_FILE"]
        assert path.startswith(IMAGE_ROOT + "/"), name
        local = ROOT / Path(path).relative_to(IMAGE_ROOT)
        assert local.resolve() == Path(profile).resolve(), name
        assert "RMW_IMPLEMENTATION" not in env  # the profile is Fast DDS's


def test_the_operator_laptop_recipe_leaves_the_profile_out():
    env = services({"DISCOVERY_RANGE": "SUBNET", "FASTDDS_PROFILE": ""})["policy"]["environment"]
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and env["FASTRTPS_DEFAULT_PROFILES_FILE"] == ""


# --- the build context ------------------------------------------------------------------------------------------
def dockerignore_patterns(path: Path) -> list[str]:
    lines = [line.strip() for line in path.read_text().splitlines()]
    patterns = [line for line in lines if line and not line.startswith("#")]
    assert not [p for p in patterns if p.startswith("!")], "exceptions are not modelled here"
    return patterns


def excluded(path: str, patterns: list[str]) -> bool:
    """Docker's rule (moby/patternmatcher): a pattern is a filepath.Match against the path from the context root,
    `**` any number of directories; a path is excluded when it or one of its parent directories matches."""
    def regex(pattern: str) -> re.Pattern:
        out, i = "", 0
        pattern = pattern.strip("/")
        while i < len(pattern):
            if pattern.startswith("**/", i):
                out, i = out + "(?:.*/)?", i + 3
            elif pattern.startswith("**", i):
                out, i = out + ".*", i + 2
            elif pattern[i] == "*":
                out, i = out + "[^/]*", i + 1
            elif pattern[i] == "?":
                out, i = out + "[^/]", i + 1
            else:
                out, i = out + re.escape(pattern[i]), i + 1
        return re.compile(out + r"\Z")

    compiled = [regex(p) for p in patterns]
    parts = path.strip("/").split("/")
    prefixes = ["/".join(parts[:k]) for k in range(1, len(parts) + 1)]
    return any(r.match(p) for r in compiled for p in prefixes)


def test_the_matcher_follows_dockers_rules():
    assert excluded("ros2_ws/build/go1_hw_bridge/CMakeCache.txt", ["ros2_ws/build"])
    assert excluded("a/b/__pycache__/x.pyc", ["**/__pycache__"]) and excluded("__pycache__/x", ["**/__pycache__"])
    assert not excluded("src/runs/x", ["runs"]) and excluded("runs/x", ["runs"])
    assert not excluded("ros2_ws/src/pkg/setup.py", ["ros2_ws/build", "**/*.egg-info"])


def gitignore_samples() -> list[str]:
    """A path for every .gitignore pattern (at the root and, for a pattern without a slash, one level down)."""
    samples = []
    for line in (ROOT / ".gitignore").read_text().splitlines():
        line = line.strip()
        if not line or line.startswith(("#", "!")):
            continue
        anchored = line.startswith("/") or "/" in line.rstrip("/")
        path = line.strip("/").replace("*", "a") + ("/x" if line.endswith("/") else "")
        samples += [path] if anchored else [path, f"some/dir/{path}"]
    return samples


def test_the_root_dockerignore_leaves_out_everything_git_ignores_and_nothing_it_tracks():
    """The classic builder reads only <context>/.dockerignore; BuildKit reads a Dockerfile.<name>.dockerignore
    instead where one exists. The venv and ros2_ws/build (its CMakeCache.txt names this machine's path, and the
    image's colcon build fails on it) must never be copied; every tracked file is (the image builds from it)."""
    patterns = dockerignore_patterns(ROOT / ".dockerignore")
    ignored_here = subprocess.run(["git", "ls-files", "--others", "--ignored", "--exclude-standard", "--directory"],
                                  cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    must_leave_out = [".git/HEAD", ".venv/bin/python", "ros2_ws/build/go1_hw_bridge/CMakeCache.txt",
                      "ros2_ws/install/setup.bash", "ros2_ws/log/latest", *gitignore_samples(), *ignored_here]
    assert [p for p in must_leave_out if not excluded(p, patterns)] == []
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    assert tracked and [p for p in tracked if excluded(p, patterns)] == []


def test_a_per_dockerfile_ignore_file_would_leave_out_as_much_as_the_root_one():
    """BuildKit would read Dockerfile.<name>.dockerignore instead of the root file: none is kept (one list), and
    one that is added must leave out at least what the root file does."""
    root = set(dockerignore_patterns(ROOT / ".dockerignore"))
    dockerfiles = {p.name for p in (ROOT / "docker").glob("Dockerfile.*") if not p.name.endswith(".dockerignore")}
    assert dockerfiles == {"Dockerfile.onboard", "Dockerfile.sim"}
    for extra in (ROOT / "docker").glob("Dockerfile.*.dockerignore"):
        assert root <= set(dockerignore_patterns(extra)), extra.name
    compose = yaml.safe_load(COMPOSE.read_text())["services"]["policy"]["build"]
    assert (COMPOSE.parent / compose["context"]).resolve() == ROOT  # the context the root file belongs to


# --- real time ------------------------------------------------------------------------------------------------
def refusing_chrt(tmp_path: Path) -> dict[str, str]:
    """An environment whose `chrt` fails as util-linux's does where SCHED_FIFO is not allowed."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    chrt = bin_dir / "chrt"
    chrt.write_text("#!/bin/sh\necho 'chrt: failed to set pid 0's policy: Operation not permitted' >&2\nexit 1\n")
    chrt.chmod(0o755)
    return dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}", ROS_SETUP="/dev/null", WORKSPACE_SETUP="/dev/null")


def test_the_entrypoint_runs_a_chrt_command_at_normal_priority_where_fifo_is_refused(tmp_path):
    env = refusing_chrt(tmp_path)
    result = subprocess.run([str(ENTRYPOINT), "chrt", "--fifo", "10", "sh", "-c", "echo ran as $0", "node"], env=env,
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 0 and result.stdout == "ran as node\n", result.stderr
    assert result.stderr.splitlines() == ["entrypoint: SCHED_FIFO priority 10 refused here; starting sh at normal "
                                          "priority"]


def test_the_entrypoint_keeps_chrt_where_fifo_is_allowed():
    if subprocess.run(["chrt", "--fifo", "1", "true"], capture_output=True).returncode != 0:
        pytest.skip("SCHED_FIFO is not allowed to this user here")
    env = dict(os.environ, ROS_SETUP="/dev/null", WORKSPACE_SETUP="/dev/null")
    result = subprocess.run([str(ENTRYPOINT), "chrt", "--fifo", "10", "sh", "-c", "chrt -p $$"], env=env,
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 0 and "SCHED_FIFO" in result.stdout and "priority: 10" in result.stdout
    assert result.stderr == ""


@pytest.mark.integration
def test_compose_sim_service_starts_where_realtime_is_refused(tmp_path):
    """compose's own sim command through the entrypoint, on a host whose chrt is refused: the node runs."""
    sim = services()["sim"]
    assert sim["command"][:3] == ["chrt", "--fifo", "10"]
    env = isolated_env(base=refusing_chrt(tmp_path))
    env["WORKSPACE_SETUP"] = str(ROOT / "ros2_ws" / "install" / "setup.bash")
    log = tmp_path / "sim.log"
    with log.open("w") as out:
        proc = subprocess.Popen([str(ENTRYPOINT), *sim["command"]], cwd=ROOT, env=env, stdout=out,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60.0
        while proc.poll() is None and "physics 250 Hz" not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(2.0)  # running, not only started
        assert proc.poll() is None and "physics 250 Hz" in log.read_text(), log.read_text()
        assert "SCHED_FIFO priority 10 refused here; starting sim_bridge_node at normal priority" in log.read_text()
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 0, log.read_text()[-2000:]
