"""One source per input, without ROS (issue 25): remote frames no hand can make, the remote's release chord, who
may release an e-stop (settings), the local console, and the publisher gate for /faults and /joy."""

from __future__ import annotations

import math
import os
import socket
import stat
import struct
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from impaired_loco.joystick import MAX_BUTTONS
from impaired_loco_ros.sources import FOREIGN, SEVERAL, UNLISTED, SourceGate

from go1_hw_bridge import console, remote, settings
from go1_hw_bridge.errors import ConfigError

CONFIG = Path(__file__).resolve().parents[1] / "config"


def frame(btn: int = 0, lx: float = 0.0, ly: float = 0.0, rx: float = 0.0, ry: float = 0.0, l2: float = 0.0) -> bytes:
    """wirelessRemote bytes by hand (head, buttons, lx, rx, ry, L2, ly, idle), any float32 allowed."""
    return b"\x55\x51" + struct.pack("<H5f", btn, lx, rx, ry, l2, ly) + bytes(16)


def bits(*names: str) -> int:
    return sum(1 << remote.BUTTON_NAMES.index(n) for n in names)


def test_a_frame_with_every_button_is_refused_and_reads_released():
    state, problem = remote.read(frame(0xFFFF))
    assert "16 buttons at once" in problem
    assert state == remote.RemoteState()
    axes, buttons = remote.to_joy(state)
    assert axes == [0.0] * 5 and buttons == [0] * 16


@pytest.mark.parametrize("value", [-3e38, 3e38, math.nan, math.inf, -1.2])
def test_a_stick_beyond_full_travel_is_refused_not_full_stick(value):
    state, problem = remote.read(frame(bits("L1"), lx=value))
    assert problem is not None and problem.startswith("lx"), problem
    assert state.lx == 0.0 and not state.buttons  # zero, not -1 (what the clamp used to make of -3e38)


def test_plausible_frames_read_as_before():
    state, problem = remote.read(frame(bits("L1", "L2", "B"), lx=1.03, ly=-0.5, l2=1.0))
    assert problem is None and state.buttons == {"L1", "L2", "B"}
    assert state.lx == 1.0 and state.ly == -0.5  # within the tolerance: clamped to full travel
    assert remote.read(frame(bits("up", "down")))[1] == "up and down at once"
    assert remote.read(frame(bits("R1", "L1", "A", "B", "X")))[1].startswith("5 buttons")


@given(st.binary(min_size=40, max_size=40))
def test_any_frame_is_refused_or_a_reading_in_range(raw):
    state, problem = remote.read(raw)
    if problem is not None:
        assert state == remote.RemoteState()
        return
    axes, _ = remote.to_joy(state)
    assert all(-1.0 <= a <= 1.0 for a in axes) and len(state.buttons) <= MAX_BUTTONS
    assert not {"up", "down"} <= state.buttons and not {"left", "right"} <= state.buttons


def chord_frames(hold: remote.ChordHold, buttons, t0: float, t1: float, dt: float = 0.02) -> list[float]:
    """Times at which `hold` fires while `buttons` are held from t0 to t1 (frames every dt)."""
    fired, t = [], t0
    while t < t1:
        if hold.update(None if buttons is None else remote.RemoteState(buttons=frozenset(buttons)), t):
            fired.append(t)
        t += dt
    return fired


def test_the_release_chord_needs_its_buttons_alone_for_the_hold_time_then_fires_once():
    hold = remote.ChordHold(frozenset({"L2", "select"}), 1.0)
    fired = chord_frames(hold, {"L2", "select"}, 0.0, 3.0)
    assert len(fired) == 1 and 1.0 <= fired[0] < 1.05  # once, after 1 s, though held 3 s
    assert chord_frames(hold, set(), 3.0, 3.1) == []
    assert chord_frames(hold, {"L2", "select", "L1"}, 3.1, 5.0) == []  # with another button: not alone
    assert chord_frames(hold, {"L2"}, 5.0, 5.1) == []
    half = chord_frames(hold, {"L2", "select"}, 5.1, 5.7)
    refused = chord_frames(hold, None, 5.7, 5.72)  # one refused frame: the count starts again
    assert half == refused == [] and chord_frames(hold, {"L2", "select"}, 5.72, 6.5) == []
    assert len(chord_frames(hold, {"L2", "select"}, 6.5, 7.0)) == 1
    gap = remote.ChordHold(frozenset({"L2", "select"}), 1.0)
    assert chord_frames(gap, {"L2", "select"}, 0.0, 0.6) == []
    assert chord_frames(gap, {"L2", "select"}, 0.9, 1.5) == []  # a gap of 0.3 s between frames: from the start


def test_the_estop_chord_fires_at_once_whatever_else_is_held_and_once_per_press():
    press = remote.ChordPress(frozenset({"L2", "B"}))
    states = [{"L1"}, {"L1", "L2"}, {"L1", "L2", "B"}, {"L2", "B"}, None, {"L2", "B"}, {"B"}, {"L2", "B"}]
    fired = [press.update(None if s is None else remote.RemoteState(buttons=frozenset(s))) for s in states]
    assert fired == [False, False, True, False, False, False, False, True]
    with pytest.raises(ConfigError, match="estop_chord"):
        settings.from_parameters({"inputs.estop_chord": ["L2"]})
    with pytest.raises(ConfigError, match="estop_chord"):
        settings.from_parameters({"inputs.estop_chord": ["L2", "select"]})  # holding the release would latch


def test_a_corrupt_frame_never_releases_an_estop():
    hold = remote.ChordHold(frozenset({"L2", "select"}), 1.0)
    for k in range(200):  # 4 s of frames with every button: never a release
        state, problem = remote.read(frame(0xFFFF))
        assert not hold.update(None if problem else state, 0.02 * k)


def test_who_may_release_an_estop_is_configured_and_never_the_network_on_the_robot():
    defaults = settings.from_parameters({})
    assert "service" not in defaults.inputs.estop_reset_authority
    assert defaults.inputs.faults_source == "/fault_manager"
    real = yaml.safe_load((CONFIG / "hw_bridge_real_go1.yaml").read_text())["hw_bridge"]["ros__parameters"]
    assert set(real["inputs"]["estop_reset_authority"]) == {"remote", "console"}
    with pytest.raises(ConfigError, match="a CAN bus carries no remote"):
        settings.from_parameters({"transport": "can", "inputs.estop_reset_authority": ["remote"]})
    assert settings.from_parameters({"transport": "can"}).inputs.estop_reset_authority == ("console",)
    for bad in ({"inputs.estop_reset_authority": ["network"]}, {"inputs.estop_reset_authority": []},
                {"inputs.reset_chord": ["L2"]}, {"inputs.reset_chord": ["up", "down"]},
                {"inputs.reset_chord": ["L2", "Z"]}, {"inputs.reset_hold": 0.0},
                {"inputs.faults_source": "fault_manager"}):
        with pytest.raises(ConfigError, match="inputs: "):
            settings.from_parameters(bad)


def test_the_console_releases_through_a_private_socket(tmp_path):
    requests = []

    def handle(line: str) -> tuple[bool, str]:
        requests.append(line)
        return line == console.RELEASE, "e-stop reset" if line == console.RELEASE else "unknown"

    path = tmp_path / "private" / "console.sock"
    server = console.ConsoleServer(path, handle, private_dir=True)
    server.start()
    try:
        assert stat.S_IMODE(path.stat().st_mode) == 0o600 and stat.S_IMODE(path.parent.stat().st_mode) == 0o700
        assert console.request(path) == (True, "e-stop reset")
        assert console.request(path, "stand_up") == (False, "unknown")
        with pytest.raises(console.ConsoleError, match="another bridge serves the console"):
            console.ConsoleServer(path, handle)
        result = subprocess.run([sys.executable, "-m", "go1_hw_bridge.console", "--socket", str(path)],
                                capture_output=True, text=True, timeout=60)
        assert result.returncode == 0 and result.stdout.strip() == "released: e-stop reset", result
    finally:
        server.close()
    assert requests == [console.RELEASE, "stand_up", console.RELEASE] and not path.exists()


def test_the_console_refuses_a_shared_directory_a_file_in_its_place_and_clears_a_stale_socket(tmp_path):
    shared = tmp_path / "shared"
    shared.mkdir(mode=0o777)
    os.chmod(shared, 0o777)
    with pytest.raises(console.ConsoleError, match="must be a directory of this user's only"):
        console.ConsoleServer(shared / "console.sock", lambda line: (True, ""), private_dir=True)
    (tmp_path / "file.sock").write_text("")
    with pytest.raises(console.ConsoleError, match="not a socket"):
        console.ConsoleServer(tmp_path / "file.sock", lambda line: (True, ""))
    stale = tmp_path / "stale.sock"
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as dead:
        dead.bind(str(stale))  # bound, never listening: what a SIGKILLed bridge leaves behind
    server = console.ConsoleServer(stale, lambda line: (True, "released"))
    server.start()
    try:
        assert console.request(stale) == (True, "released")
    finally:
        server.close()


def test_the_release_cli_without_a_bridge_is_one_line_and_its_help_says_how(tmp_path):
    result = subprocess.run([sys.executable, "-m", "go1_hw_bridge.console", "--socket", str(tmp_path / "none.sock")],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result
    assert "no bridge console" in result.stderr and "Traceback" not in result.stderr
    help_text = subprocess.run([sys.executable, "-m", "go1_hw_bridge.console", "--help"],
                               capture_output=True, text=True, timeout=60)
    assert help_text.returncode == 0 and "estop_reset_authority" in help_text.stdout and "--socket" in help_text.stdout
    assert console.default_socket_path(7, "/hw_bridge").name == "domain7_hw_bridge.sock"


def test_the_source_gate_follows_one_node():
    gate = SourceGate("/faults", "/fault_manager")
    manager, rogue = (b"\x01", "/fault_manager"), (b"\x02", "/rogue")
    assert gate.admit([manager], 1) is None and gate.admit([manager], 2) is None
    assert gate.admit([rogue], 1)[0] == SEVERAL  # its number went back: another writer, before the graph says so
    assert gate.admit([rogue], 2)[0] == FOREIGN
    assert gate.admit([manager, rogue], 3)[0] == SEVERAL
    assert gate.admit([], 4)[0] == UNLISTED
    assert gate.admit([manager], 5) is None
    learned = SourceGate("/joy")
    assert learned.admit([manager, rogue], 1)[0] == SEVERAL and learned.expected == ""  # none learned from two
    unnamed = (b"\x03", "_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_")  # an endpoint before its node is known
    assert learned.admit([unnamed], 2)[0] == UNLISTED and learned.expected == ""
    assert learned.admit([(b"\x03", "/hw_bridge")], 3) is None and learned.expected == "/hw_bridge"
    assert learned.admit([rogue], 4)[0] == FOREIGN  # the first seen stays the one followed
    assert learned.admit([(b"\x04", "/hw_bridge")], 1)[0] == SEVERAL  # restarted: its first message
    assert learned.admit([(b"\x04", "/hw_bridge")], 2) is None  # then followed again
