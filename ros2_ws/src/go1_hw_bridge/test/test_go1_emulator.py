"""go1_emulator checked by a peer nobody here wrote: the official SDK client (robot_interface) drives it.

Plus the motor-board law in-process, and bad datagrams thrown at the emulator."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from impaired_loco import robot_spec as spec

from go1_hw_bridge import go1_protocol as p
from go1_hw_bridge.go1_emulator import Go1Board

sdk = pytest.importorskip("unitree_legged_sdk.robot_interface")
N = spec.NUM_JOINTS


@pytest.fixture
def emulator(udp_ports, tmp_path):
    """A go1_emulator process (full model, lying) and an SDK client connected to it."""
    robot_port, local_port = udp_ports
    summary = tmp_path / "summary.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "go1_hw_bridge.go1_emulator", "--port", str(robot_port), "--model", "full",
         "--summary", str(summary)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    assert "LowCmd on" in proc.stdout.readline()
    udp = sdk.UDP(p.LEVEL_LOW, local_port, "127.0.0.1", robot_port)
    yield udp, robot_port, proc, summary
    if proc.poll() is None:
        proc.terminate()
        proc.wait(10)


def run_sdk(udp, seconds: float, q_target=None, kp=0.0, kd=spec.DAMPING_KD, ramp=0.0, min_states: int = 0):
    """The SDK example loop at 500 Hz: Recv, GetRecv, fill LowCmd, SetSend, Send. Returns the states seen.

    Runs `seconds`, and on until `min_states` states came (at most 10 s): a loaded machine stretches the exchange,
    and what a test asks is that states keep coming, not at which rate this process gets the CPU."""
    cmd, state = sdk.LowCmd(), sdk.LowState()
    udp.InitCmdData(cmd)
    seen, start, q0 = [], time.monotonic(), None
    while (elapsed := time.monotonic() - start) < seconds or (len(seen) < min_states and elapsed < 10.0):
        if udp.Recv() == 0:
            udp.GetRecv(state)
            q = np.array([m.q for m in state.motorState[:N]])
            q0 = q if q0 is None else q0
            seen.append((q, list(state.footForce), list(state.imu.quaternion), state.tick,
                         [m.tauEst for m in state.motorState[:N]]))
        goal = np.zeros(N) if q_target is None else q_target
        u = min(1.0, (time.monotonic() - start) / ramp) if ramp else 1.0
        target = goal if q0 is None else q0 + u * (goal - q0)
        for i, m in enumerate(cmd.motorCmd[:N]):
            m.q, m.dq, m.Kp, m.Kd, m.tau = float(target[i]), 0.0, kp, kd, 0.0
        udp.SetSend(cmd)
        udp.Send()
        time.sleep(0.002)
    return seen


def test_sdk_client_gets_valid_low_states(emulator):
    udp, *_ = emulator
    seen = run_sdk(udp, 0.5, min_states=100)
    assert len(seen) >= 100  # ~250 replies in the 0.5 s on an idle machine
    q, feet, quat, tick, _ = seen[-1]
    np.testing.assert_allclose(q, spec.LYING_JOINT_POS, atol=0.3)  # lying, sinking in damping
    assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-5)
    ticks = [s[3] for s in seen]
    assert ticks == sorted(ticks) and ticks[-1] > ticks[0]


def test_sdk_client_stands_the_robot_up(emulator):
    udp, robot_port, proc, summary = emulator
    seen = run_sdk(udp, 3.0, q_target=spec.DEFAULT_JOINT_POS, kp=spec.STAND_KP, kd=spec.STAND_KD, ramp=1.5)
    q, feet, *_ = seen[-1]
    np.testing.assert_allclose(q, spec.DEFAULT_JOINT_POS, atol=0.15)
    weight = spec.TOTAL_MASS * 9.81
    assert sum(feet) == pytest.approx(weight, rel=0.25)  # the feet carry the robot (N on the wire)
    tau_est = np.array(seen[-1][4])
    assert np.any(np.abs(tau_est) > 1.0)  # the thighs and calves work against gravity
    proc.terminate()
    proc.wait(10)
    result = json.loads(summary.read_text())
    assert result["end_height"] > 0.2 and result["max_tilt_deg"] < 15.0
    assert result["counters"]["commands"] == result["counters"]["states"] > 500


def test_bad_datagrams_are_counted_and_the_emulator_goes_on(emulator):
    udp, robot_port, proc, summary = emulator
    good = p.encode_low_cmd(p.MotorCommands())
    corrupted = bytearray(good)
    corrupted[50] ^= 0xFF
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for packet in (good[:600], good + bytes(10), b"\x00" + good[1:], bytes(corrupted), b""):
            raw.sendto(packet, ("127.0.0.1", robot_port))
    assert len(run_sdk(udp, 0.2, min_states=20)) >= 20  # the emulator answers on after the bad datagrams
    proc.terminate()
    proc.wait(10)
    counters = json.loads(summary.read_text())["counters"]
    assert counters["bad_length"] == 3 and counters["bad_header"] == 1 and counters["bad_crc"] == 1


def test_board_law_per_motor():
    board = Go1Board("training", "standing")
    q, dq = board.joint_state()
    assert board.motor_torque(q, dq).tolist() == [0.0] * N  # motors off before the first command
    cmd = p.MotorCommands()
    cmd.q[:N], cmd.dq[:N] = q + 0.1, 0.0
    cmd.kp[:N], cmd.kd[:N], cmd.tau[:N] = 20.0, 1.0, 0.5
    dq = np.full(N, 2.0)
    board.command = cmd
    np.testing.assert_allclose(board.motor_torque(q, dq), 20.0 * 0.1 + 1.0 * (0.0 - 2.0) + 0.5)
    cmd.q[0], cmd.dq[1] = p.POS_STOP_F, p.VEL_STOP_F  # "no position loop" / "no velocity loop"
    cmd.mode[2] = p.MODE_DAMPING
    cmd.tau[3] = 500.0
    tau = board.motor_torque(q, dq)
    assert tau[0] == pytest.approx(-2.0 + 0.5) and tau[1] == pytest.approx(2.0 + 0.5)
    assert tau[2] == pytest.approx(-spec.DAMPING_KD * 2.0)
    assert tau[3] == pytest.approx(spec.TORQUE_LIMIT[3])
