"""hw_bridge_node as a process: a fault manager SIGKILLed and restarted is followed again at once (issue 25).

The killed node's endpoint stays on the graph for its DDS lease (~20 s, Fast DDS defaults): the bridge, which
follows /faults from one source, refused the restart's /faults as "several publishers" all that time (19.8 s
measured), so a fault cleared by the restarted fault manager stayed on the motor. The source is the node's name
(impaired_loco_ros.sources.NamedSource, the sim bridge's too).
"""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

from hw_bridge_rig import HERE, bridge_rig, ros_env, stand_up
from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode

pytestmark = [pytest.mark.integration, pytest.mark.slow]
FL_CALF = spec.resolve_joint("FL_calf").index
# The restart's first /faults is refused (its sequence numbers start again at 1, as a second live writer's would),
# its second, 0.5 s later at the fault manager's 2 Hz, is taken; the rest is the loaded machine's allowance.
TAKEN_WITHIN = 1.5  # s from the restarted publisher's match to the LowCmd that shows its /faults


def start_fault_manager(domain: int, mode: int) -> tuple[subprocess.Popen, float]:
    """The stand-in publishing FL_calf `mode`, and when its publisher matched the bridge's subscription."""
    proc = subprocess.Popen([sys.executable, str(HERE / "fault_manager_standin.py"), "FL_calf", str(int(mode))],
                            env=ros_env(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = proc.stdout.readline().split()
    assert line[:1] == ["matched"], line
    return proc, float(line[1])


def test_a_fault_manager_restarted_after_sigkill_is_followed_at_once(udp_ports):
    managers = []
    with bridge_rig(udp_ports) as rig:
        fake, probe, domain = rig.fake, rig.probe, rig.domain
        try:
            rig.launch()
            stand_up(probe, attempts=3)
            first, t_matched = start_fault_manager(domain, FaultMode.ZERO_TORQUE)
            managers.append(first)
            t_limp = fake.first_since(t_matched, lambda c: c.kp[FL_CALF] == 0.0 and c.kp[0] == spec.STAND_KP)
            print(f"first fault manager's zero_torque at the motor {t_limp - t_matched:.3f} s after its match")
            first.send_signal(signal.SIGKILL)
            first.wait()
            restarted, t_matched = start_fault_manager(domain, 0)  # the restart clears the fault
            managers.append(restarted)
            t_clear = fake.first_since(t_matched, lambda c: c.kp[FL_CALF] == spec.STAND_KP, timeout=30.0)
            _, message, values = probe.bridge_status()
            print(f"restarted fault manager's clear at the motor {t_clear - t_matched:.3f} s after its match; "
                  f"publishers on the graph: {values['faults_publishers']}")
            assert values["mode"] == "hold", message
            assert t_clear - t_matched <= TAKEN_WITHIN, values
        finally:  # the managers killed before the bridge stops
            for proc in managers:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
