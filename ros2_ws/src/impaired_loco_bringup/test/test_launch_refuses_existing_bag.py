"""An existing bag folder is refused before anything starts: by `ros2 launch` of demo and bringup, and by the CLI.

Recording into an existing folder fails in the recorder; before, the trial ran anyway unrecorded, the launch exited
0 and trial_report then read the old bag. Likewise a read-only place for the bag, and a recorder that dies
while the trial runs (the launch stops the trial and exits 1, as the CLI does; Ctrl-C stays a clean stop).
The launch cases run the real `ros2 launch` of ../shared/ros2cli (the ROS 2 command line's sources, installed into
ros2_ws/build/ros2cli once), and skip where that folder is absent.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from impaired_loco_bringup import cli
from impaired_loco_bringup.processes import NodeSpec, ProcessGroup, isolated_env


@pytest.fixture
def old_bag(tmp_path: Path) -> Path:
    bag = tmp_path / "demo"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("an earlier trial\n")
    return bag


def _launch(env: dict[str, str], launch_file: str, *arguments: str, timeout: float = 120) -> tuple[int, str]:
    proc = subprocess.Popen(["ros2", "launch", "impaired_loco_bringup", launch_file, *arguments], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGINT)  # it started the trial after all: stop it and its nodes
        out, _ = proc.communicate(timeout=30)
        pytest.fail(f"ros2 launch {launch_file} ran on into an existing bag folder:\n{out[-3000:]}")
    return proc.returncode, out


@pytest.mark.parametrize("launch_file", ["demo.launch.py", "bringup.launch.py"])
def test_ros2_launch_refuses_an_existing_bag_folder_before_any_node(ros2_env, old_bag, launch_file):
    code, out = _launch(ros2_env, launch_file, f"output_dir:={old_bag}")
    assert code != 0, out
    errors = [line for line in out.splitlines() if "[ERROR]" in line]
    assert len(errors) == 1 and f"the bag directory {old_bag} exists" in errors[0], out
    assert "process started" not in out and "Traceback" not in out, out  # no node, no timeline
    assert sorted(p.name for p in old_bag.iterdir()) == ["metadata.yaml"]  # the old bag is untouched
    assert (old_bag / "metadata.yaml").read_text() == "an earlier trial\n"


def test_cli_bringup_refuses_an_existing_bag_folder_before_any_node(old_bag, monkeypatch, capsys):
    started = []
    monkeypatch.setattr(ProcessGroup, "start", lambda self, spec, name=None: started.append(spec))
    assert cli.main(["bringup", "--out", str(old_bag)]) == 1
    err = capsys.readouterr().err.strip()
    assert err == (f"bringup: the bag directory {old_bag} exists; give a new one (a bag is never appended to or "
                   "overwritten), or remove it")
    assert started == []
    # Without a recorder there is no bag to refuse.
    assert cli.bag_dir_problem(cli.parser().parse_args(["bringup", "--no-record", "--out", str(old_bag)])) is None


class FakeNode(NodeSpec):
    """A node of the bringup as a short Python process: `exit_after` s, or until a signal."""

    def command(self) -> list[str]:
        seconds = dict(self.params).get("exit_after", 60)
        return [sys.executable, "-c", f"import time\ntry:\n    time.sleep({seconds})\nexcept KeyboardInterrupt:\n"
                "    pass"]


@pytest.mark.parametrize("how", ["a node exits", "ctrl-c"])
def test_cli_bringup_stop_line_lists_every_node(monkeypatch, capsys, how):
    names = ["sim_bridge_node", "fault_manager", "tf_publisher", "policy_node", "trial_recorder"]

    def specs(args: argparse.Namespace) -> list[NodeSpec]:
        # The tf publisher dies after a second, as a node that fails at start-up would: bringup stops the rest.
        dies = "tf_publisher" if how == "a node exits" else None
        return [FakeNode("impaired_loco_controller", n, params={"exit_after": 1 if n == dies else 60}) for n in names]

    monkeypatch.setattr(cli, "bringup_specs", specs)
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    ctrl_c = threading.Timer(2.0, os.kill, (os.getpid(), signal.SIGINT))  # the operator's Ctrl-C, once all run
    try:
        start = time.monotonic()
        if how == "ctrl-c":
            ctrl_c.start()
        assert cli.main(["bringup", "--no-record"]) == (0 if how == "ctrl-c" else 1)
        assert time.monotonic() - start < 30
    finally:
        ctrl_c.cancel()
        for sig, handler in saved.items():
            signal.signal(sig, handler)
    out = capsys.readouterr().out
    stopped = next(line for line in out.splitlines() if line.startswith("bringup: stopped "))
    for name in names:
        assert f"{name} (" in stopped, stopped
    assert stopped.index("policy_node") < stopped.index("sim_bridge_node")  # the policy node is stopped first


def test_cli_bringup_refuses_a_read_only_place_for_the_bag(tmp_path, monkeypatch, capsys):
    disk = tmp_path / "ro"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m,ro", "tmpfs", str(disk)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip("cannot mount a tmpfs here: needs CAP_SYS_ADMIN")
    try:
        monkeypatch.setattr(ProcessGroup, "start", lambda self, spec, name=None: pytest.fail("a node was started"))
        assert cli.main(["bringup", "--out", str(disk / "trials" / "t1")]) == 1
        err = capsys.readouterr().err.strip()
        assert err == f"bringup: cannot create the bag directory {disk / 'trials' / 't1'}: {disk} is not writable " \
                      "(a read-only mount?)"
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def _read_until(proc: subprocess.Popen, pattern: str, timeout: float, seen: list[str]) -> re.Match:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        if match := re.search(pattern, line):
            return match
    pytest.fail(f"no {pattern!r} from ros2 launch in {timeout} s:\n{''.join(seen[-40:])}")


@pytest.mark.parametrize("how", ["recorder killed", "ctrl-c"])
def test_ros2_launch_bringup_stops_when_a_node_exits_and_not_on_ctrl_c(ros2_env, tmp_path, how):
    """A recorder that dies (a full disk, a kill) leaves the trial unrecorded: the launch stops every node and
    exits 1, as the CLI's bringup does. Ctrl-C is still a clean stop: exit 0, the bag closed."""
    bag = tmp_path / "bag"
    proc = subprocess.Popen(["ros2", "launch", "impaired_loco_bringup", "bringup.launch.py", f"output_dir:={bag}",
                             "realtime:=false"], env=ros2_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    seen: list[str] = []
    try:
        pid = int(_read_until(proc, r"\[trial_recorder-\d+\]: process started with pid \[(\d+)\]", 120, seen)[1])
        _read_until(proc, r"recording \d+ topics", 120, seen)
        if how == "ctrl-c":
            os.kill(proc.pid, signal.SIGINT)
        else:
            os.kill(pid, signal.SIGKILL)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate(timeout=30)
    out = "".join(seen) + out
    assert "Traceback" not in out, out[-4000:]
    if how == "ctrl-c":
        assert proc.returncode == 0, out[-4000:]
        assert "bag closed" in out and (bag / "metadata.yaml").is_file()
    else:
        assert proc.returncode == 1, out[-4000:]
        errors = [line for line in out.splitlines() if "[ERROR] [launch]" in line]
        assert len(errors) == 1 and re.search(r"trial_recorder-\d+ exited with code -9; stopping the others",
                                              errors[0]), out[-4000:]
    # Every node of the launch is gone (the launch waits for its processes before it exits).
    leftover = subprocess.run(["pgrep", "-s", str(proc.pid)], capture_output=True, text=True).stdout.split()
    assert leftover == [], leftover
