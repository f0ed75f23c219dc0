"""go1_hw, the operator's command line, against hw_bridge_node and the fake Go1 (issue 26: the pip world had no
command for the bridge's services).

Each verb as a process, as an operator runs it: its exit code (0 accepted, 1 refused, 2 no bridge), one line, and
what reached the motors. `release` only through the local console; without a bridge, one line and exit 2.
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from hw_bridge_rig import bridge_rig, is_damping, random_domain, ros_env
from impaired_loco import robot_spec as spec

from go1_hw_bridge import cli

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def go1_hw(domain: int, *args: str, timeout: float = 20.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "go1_hw_bridge.cli", "--timeout", str(timeout), *args],
                          capture_output=True, text=True, timeout=timeout + 60, env=ros_env(domain))


def one_line(result: subprocess.CompletedProcess) -> str:
    out = (result.stdout + result.stderr).strip()
    assert "\n" not in out and "Traceback" not in out, out
    return out


def test_every_verb_against_the_bridge(udp_ports, tmp_path):
    socket_path = tmp_path / "console.sock"
    with bridge_rig(udp_ports) as rig:
        fake, probe, domain = rig.fake, rig.probe, rig.domain
        rig.launch(f"inputs.console_socket:={socket_path}")
        status = go1_hw(domain, "status")
        assert status.returncode == 0 and one_line(status).startswith("ok: status: damping"), status

        stood = go1_hw(domain, "stand-up")
        assert stood.returncode == 0 and "ok: stand-up" in one_line(stood), stood
        probe.wait_bridge_status(lambda _l, _m, v: v["mode"] == "hold", timeout=15.0)
        fake.wait_until(time.monotonic())
        assert fake.commands[-1][1].kp[0] == spec.STAND_KP

        # Nothing publishes /joint_commands: enable is refused with the bridge's reason, exit 1.
        refused = go1_hw(domain, "enable")
        assert refused.returncode == 1 and one_line(refused).startswith("refused: enable: "), refused
        rig.publisher("--rate", "50")
        deadline = time.monotonic() + 30.0  # the publisher's discovery
        while (enabled := go1_hw(domain, "enable")).returncode != 0:
            assert enabled.returncode == 1 and time.monotonic() < deadline, enabled
            time.sleep(0.5)
        probe.wait_bridge_status(lambda _l, _m, v: v["mode"] == "command", timeout=10.0)
        handover = go1_hw(domain, "handover")  # no other publisher to hand over to
        assert handover.returncode == 1 and "refused: handover" in one_line(handover), handover

        estop = go1_hw(domain, "estop")
        assert estop.returncode == 0 and "e-stop latched" in one_line(estop), estop
        t_estop = time.monotonic()
        fake.wait_until(t_estop + 0.1)
        assert all(is_damping(c) for t, c in fake.since(t_estop + 0.005))
        again = go1_hw(domain, "stand-up")
        assert again.returncode == 1 and "go1_estop_release" in one_line(again), again

        released = go1_hw(domain, "release", "--socket", str(socket_path))
        assert released.returncode == 0 and one_line(released).startswith("ok: release"), released
        probe.wait_bridge_status(lambda _l, _m, v: v["estop"] == "false")
        assert go1_hw(domain, "stand-up").returncode == 0
        probe.wait_bridge_status(lambda _l, _m, v: v["mode"] == "hold", timeout=15.0)
        lie = go1_hw(domain, "lie-down")
        assert lie.returncode == 0 and "ok: lie-down" in one_line(lie), lie
        damp = go1_hw(domain, "damp")
        assert damp.returncode == 0 and "ok: damp" in one_line(damp), damp
        fake.wait_until(time.monotonic())
        assert is_damping(fake.commands[-1][1])

def test_without_a_bridge_each_verb_is_one_line_and_exit_2(tmp_path):
    domain = random_domain()
    for verb in ("stand-up", "estop"):
        result = go1_hw(domain, verb, timeout=2.0)
        assert result.returncode == 2, result
        assert f"go1_hw {verb}: no " in one_line(result) and "hw_bridge_node running" in result.stderr
    result = go1_hw(domain, "release", "--socket", str(tmp_path / "none.sock"), timeout=2.0)
    assert result.returncode == 2 and "no bridge console" in one_line(result), result
    result = go1_hw(domain, "status", timeout=2.0)
    assert result.returncode == 2 and "no hw_bridge status" in one_line(result), result


def test_release_never_calls_the_network():
    """The release verb has no service: it is the console's socket request alone."""
    assert cli.RELEASE not in cli.ACTIONS
    assert all(action.service != "/estop_reset" for action in cli.ACTIONS.values())


def test_help_names_every_verb():
    text = cli.parser().format_help()
    for verb in (*cli.ACTIONS, cli.RELEASE, cli.STATUS):
        assert verb in text
