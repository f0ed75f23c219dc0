"""Unit tests of process handling (processes.py) and of the demo's and CLI's argument handling."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from impaired_loco.policy_bundle import POLICIES_DIR
from impaired_loco_bringup import cli, demo
from impaired_loco_bringup.processes import (
    LaunchError,
    NodeSpec,
    ProcessGroup,
    executable_path,
    format_param,
    isolated_env,
)

PY = sys.executable


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie still answers kill(0); it is dead for our purpose.
    with open(f"/proc/{pid}/stat") as fh:
        return fh.read().split()[2] != "Z"


def test_a_child_that_exits_on_sigint_stops_at_once(tmp_path):
    group = ProcessGroup(log_dir=tmp_path)
    code = ("import time\ntry:\n    print('ready', flush=True)\n    time.sleep(60)\n"
            "except KeyboardInterrupt:\n    print('bye')")
    group.start([PY, "-c", code], "polite")
    deadline = time.monotonic() + 30
    while "ready" not in (tmp_path / "polite.log").read_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    codes = group.stop()
    # Exit code 0 and its goodbye: it went on the SIGINT, with no SIGTERM or SIGKILL after it.
    assert codes == {"polite": 0}
    assert "bye" in (tmp_path / "polite.log").read_text()


def test_a_child_that_ignores_sigint_and_sigterm_is_killed(tmp_path, monkeypatch):
    monkeypatch.setattr("impaired_loco_bringup.processes.SIGINT_TIMEOUT", 0.5)
    monkeypatch.setattr("impaired_loco_bringup.processes.SIGTERM_TIMEOUT", 0.5)
    code = ("import signal, time\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "signal.signal(signal.SIGTERM, signal.SIG_IGN)\nprint('ready', flush=True)\ntime.sleep(60)")
    group = ProcessGroup(log_dir=tmp_path)
    entry = group.start([PY, "-c", code], "stubborn")
    deadline = time.monotonic() + 30
    while "ready" not in (tmp_path / "stubborn.log").read_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    codes = group.stop()
    assert codes == {"stubborn": -signal.SIGKILL}
    assert not alive(entry.process.pid)


def test_no_grandchild_outlives_the_group(tmp_path):
    """A child that starts a grandchild and exits on SIGINT: the grandchild goes with the group."""
    pid_file = tmp_path / "grandchild.pid"
    code = (f"import subprocess, sys, time\np = subprocess.Popen([sys.executable, '-c', "
            f"'import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); time.sleep(60)'])\n"
            f"open({str(pid_file)!r}, 'w').write(str(p.pid))\ntime.sleep(60)")
    group = ProcessGroup(log_dir=tmp_path)
    group.start([PY, "-c", code], "parent")
    deadline = time.monotonic() + 10
    while not pid_file.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    grandchild = int(pid_file.read_text())
    group.stop()
    deadline = time.monotonic() + 10
    while alive(grandchild) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(grandchild)


def test_stop_by_name_keeps_the_others(tmp_path):
    with ProcessGroup(log_dir=tmp_path) as group:
        a = group.start([PY, "-c", "import time; time.sleep(60)"], "a")
        b = group.start([PY, "-c", "import time; time.sleep(60)"], "b")
        group.stop(["a"])
        assert a.process.poll() is not None and b.process.poll() is None
    assert b.process.poll() is not None


def test_node_spec_command_is_what_ros2_run_would_run():
    spec = NodeSpec("impaired_loco_controller", "policy_node", "policy_node.yaml",
                    {"autostart": True, "policy": "/tmp/x", "stand_duration": 1.5}, realtime_priority=10)
    cmd = spec.command()
    assert cmd[:3] == ["chrt", "--fifo", "10"]
    assert cmd[3] == str(executable_path("impaired_loco_controller", "policy_node"))
    ros = cmd[cmd.index("--ros-args") + 1:]
    assert ros[0] == "--params-file" and ros[1].endswith("impaired_loco_controller/config/policy_node.yaml")
    assert ros[2:] == ["-p", "autostart:=true", "-p", "policy:=/tmp/x", "-p", "stand_duration:=1.5"]


def test_missing_executable_and_package_say_what_to_build():
    with pytest.raises(LaunchError, match="make setup"):
        executable_path("impaired_loco_controller", "no_such_node")
    with pytest.raises(LaunchError, match="not installed"):
        executable_path("no_such_package", "x")


def test_params_and_env():
    assert format_param(False) == "false" and format_param(0.5) == "0.5" and format_param("a b") == "a b"
    env = isolated_env(42, base={"PATH": "/bin"})
    profile = Path(env.pop("FASTRTPS_DEFAULT_PROFILES_FILE"))
    assert env == {"PATH": "/bin", "ROS_DOMAIN_ID": "42", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT",
                   "ROS_PYTHON_CHECK_FIELDS": "1"}
    assert profile.is_file() and "<useBuiltinTransports>false</useBuiltinTransports>" in profile.read_text()
    cyclone = isolated_env(42, base={"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    assert cyclone["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and "FASTRTPS_DEFAULT_PROFILES_FILE" not in cyclone
    assert 1 <= int(isolated_env(base={})["ROS_DOMAIN_ID"]) <= 100


def test_demo_fault_argument():
    assert demo.FaultSpec.parse("FL_calf:zero_torque") == demo.FaultSpec("FL_calf", "zero_torque")
    assert demo.FaultSpec.parse("rr_thigh_joint locked") == demo.FaultSpec("RR_thigh", "locked")
    assert demo.FaultSpec.parse("none") is None
    with pytest.raises(ValueError, match="unknown joint"):
        demo.FaultSpec.parse("FL_knee:zero_torque")
    with pytest.raises(ValueError, match="zero_torque or locked"):
        demo.FaultSpec.parse("FL_calf:broken")


def test_demo_refuses_a_missing_bundle_clearly(capsys, tmp_path):
    assert demo.main(["--policy", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"no policy bundle at '{tmp_path / 'none'}'" in err
    shipped = sorted(p.name for p in POLICIES_DIR.glob("*") if (p / "metadata.json").is_file())
    assert all(name in err for name in shipped), err
    if "go1_fault_aware" in shipped:
        # Before: "'go1_fault_aware' is made by training (make train)", about a bundle that ships.
        assert "make train" not in err and "leave --policy out for the shipped, trained go1_fault_aware" in err
    else:
        assert "python -m impaired_loco.train.export" in err
    assert not list(tmp_path.iterdir()), "nothing may be started or written for a missing bundle"


def test_demo_short_summary_names_the_diagnosis():
    summary = {
        "distance_m": 9.87, "duration_s": 21.0, "falls": 0, "first_fall_s": None, "rmse_vx": 0.2,
        "started_down": True, "first_up_s": 6.5, "first_command_s": 6.0, "command_range_vx": None,
        "command_ranges_from": "no bundle known",
        "faults": [{"joint": "FL_calf", "mode": "zero_torque", "onset_s": 11.0, "rmse_vx_before": 0.12,
                    "rmse_vx_after": 0.25, "diagnosis": "FL_calf", "diagnosis_fraction": 0.9,
                    "diagnosis_correct": True, "detection_latency_s": None}],
        "bag": "/x/bag", "plot": "/x/report.png",
    }
    text = demo.short_summary(summary)
    assert "9.87 m" in text and "fell              no" in text
    assert "21.0 s recording" in text and "lying on the floor; up at 0.5 s" in text  # from the first command
    assert "RMSE before 0.120 m/s, after 0.250 m/s" in text and "FL_calf (90 %" in text and "correct" in text
    assert "/x/bag" in text and "/x/report.png" in text


def test_demo_short_summary_counts_falls_and_a_robot_that_never_stood():
    summary = {
        "distance_m": 0.1, "duration_s": 8.0, "falls": 2, "first_fall_s": 3.25, "rmse_vx": None, "faults": [],
        "started_down": True, "first_up_s": None, "first_command_s": None, "command_range_vx": None,
        "command_ranges_from": "no bundle known", "bag": "/x/bag", "plot": "/x/report.png",
    }
    text = demo.short_summary(summary)
    assert "YES, 2 times, first at 3.2 s" in text and "never stood up" in text


def test_cli_parses_every_subcommand():
    p = cli.parser()
    args = p.parse_args(["inject", "FL_calf", "locked", "--lock-position", "-1.2", "--duration", "3"])
    assert (args.joint, args.mode, args.lock_position, args.duration) == ("FL_calf", "locked", -1.2, 3.0)
    assert p.parse_args(["clear"]).joint == "all"
    args = p.parse_args(["cmd", "1.0", "0", "-0.2", "--duration", "2"])
    assert (args.vx, args.vy, args.yaw, args.duration) == (1.0, 0.0, -0.2, 2.0)
    assert p.parse_args(["state", "walk"]).request == "walk"
    with pytest.raises(SystemExit):
        p.parse_args(["state", "dance"])
    args = p.parse_args(["bringup", "--policy", "/tmp/b", "--autostart", "--no-record"])
    names = [s.executable for s in cli.bringup_specs(args)]
    assert names == ["sim_bridge_node", "fault_manager", "tf_publisher", "policy_node"]
    assert cli.bringup_specs(p.parse_args(["bringup"]))[-1].executable == "trial_recorder"
    joy = [(s.executable, s.params) for s in cli.joy_specs(p.parse_args(["joy", "--controller", "playstation"]))]
    assert joy == [("gamepad_node", {}), ("joy_teleop", {"mapping": "playstation", "policy": "go1_fault_aware"})]
    remote = cli.joy_specs(p.parse_args(["joy", "--controller", "go1_remote"]))
    assert [s.executable for s in remote] == ["joy_teleop"], "the hw bridge publishes the remote's /joy"
