"""The Go1 remote in wirelessRemote: byte layout by hand, round trips, and the emulator's scripted remote
read back through the official SDK binding (the bridge's own transport)."""

from __future__ import annotations

import math
import struct
import threading

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from go1_hw_bridge import go1_protocol as p
from go1_hw_bridge import remote
from go1_hw_bridge.go1_emulator import Go1Board, Go1Emulator


def test_layout_by_hand():
    # L2 (bit 5) + B (bit 9) pressed, left stick pushed right and fully up.
    raw = bytes([0x55, 0x51]) + struct.pack("<H", (1 << 5) | (1 << 9)) + struct.pack("<5f", 0.5, 0.0, 0.0, 0.8, 1.0)
    raw += bytes(16)
    state = remote.decode(raw)
    assert state.buttons == {"L2", "B"}
    assert (state.lx, state.ly, state.l2) == (0.5, 1.0, pytest.approx(0.8))
    axes, buttons = remote.to_joy(state)
    assert axes[:2] == [-0.5, 1.0], "joy convention: + left, + up"
    assert buttons[remote.JOY_BUTTONS.index("L2")] == 1 and buttons[remote.JOY_BUTTONS.index("B")] == 1
    assert sum(buttons) == 2 and len(axes) == len(remote.JOY_AXES) and len(buttons) == 16


states = st.builds(
    remote.RemoteState,
    lx=st.floats(-1, 1, width=32), ly=st.floats(-1, 1, width=32), rx=st.floats(-1, 1, width=32),
    ry=st.floats(-1, 1, width=32), l2=st.floats(0, 1, width=32),
    buttons=st.frozensets(st.sampled_from(remote.BUTTON_NAMES)),
)


@given(states)
def test_round_trip(state):
    assert remote.decode(remote.encode(state)) == state


@given(st.binary(min_size=40, max_size=40))
def test_any_40_bytes_decode_to_bounded_values(raw):
    axes, buttons = remote.to_joy(remote.decode(raw))
    assert all(math.isfinite(a) and -1.0 <= a <= 1.0 for a in axes) and set(buttons) <= {0, 1}


def test_wrong_length_and_bad_script_are_clear_errors():
    with pytest.raises(remote.RemoteError, match="39 bytes"):
        remote.decode(bytes(39))
    with pytest.raises(remote.RemoteError, match="unknown remote buttons"):
        remote.parse_script([{"t": 0, "buttons": ["Z"]}])
    with pytest.raises(remote.RemoteError, match="ly 2.0 outside"):
        remote.parse_script([{"t": 0, "ly": 2}])


def test_script_holds_each_step_until_the_next():
    steps = remote.parse_script([{"t": 2.0, "buttons": ["L2", "B"]}, {"t": 1.0, "ly": 0.5, "buttons": ["L1"]}])
    assert remote.script_state(steps, 0.5) == remote.RemoteState()
    assert remote.script_state(steps, 1.5).ly == 0.5
    assert remote.script_state(steps, 9.0).buttons == {"L2", "B"}


def test_low_state_carries_the_remote():
    fields = Go1Board(start="lying").low_state(7)
    fields.wireless_remote = remote.encode(remote.RemoteState(ly=0.25, buttons=frozenset({"start"})))
    assert p.decode_low_state(p.encode_low_state(fields)).wireless_remote == fields.wireless_remote


def test_scripted_remote_reaches_the_sdk_transport(udp_ports):
    pytest.importorskip("unitree_legged_sdk.robot_interface")
    from go1_hw_bridge.transport_udp import SdkUdpTransport, UdpConfig
    from impaired_loco.command import JointTargets

    robot_port, local_port = udp_ports
    script = remote.parse_script([{"t": 0.0, "ly": 0.6, "rx": -0.4, "buttons": ["L1"]}])
    emulator = Go1Emulator(Go1Board(start="lying"), port=robot_port, remote_script=script)
    stop = threading.Event()
    thread = threading.Thread(target=emulator.run, args=(stop,), daemon=True)
    thread.start()
    transport = SdkUdpTransport(UdpConfig(robot_ip="127.0.0.1", robot_port=robot_port, local_port=local_port))
    try:
        state = None
        for _ in range(2000):  # up to ~20 s on a loaded machine; one reply is enough
            transport.send(JointTargets.damping())
            stop.wait(0.01)
            state = transport.receive(0.0) or state
            if state is not None:
                break
        assert state is not None, "no LowState from the emulator"
        axes, buttons = remote.to_joy(remote.decode(transport.wireless_remote()))
        np.testing.assert_allclose(axes[:3], [0.0, 0.6, 0.4], atol=1e-6)  # as read: joy_teleop applies the dead zone
        assert buttons == [int(name == "L1") for name in remote.JOY_BUTTONS]
    finally:
        stop.set()
        thread.join(5)
        transport.close()
        emulator.close()


def test_emulator_refuses_a_bad_remote_script(tmp_path, capsys):
    from go1_hw_bridge.go1_emulator import main

    script = tmp_path / "remote.yaml"
    script.write_text("- {t: 0, buttons: [L3]}\n")
    assert main(["--remote-script", str(script), "--port", "0"]) == 2
    assert "unknown remote buttons ['L3']" in capsys.readouterr().err
