"""One hold for a late policy at both bridges (issue 25 item 5): impaired_loco.stop_ladder's default.

The hardware bridge's hold went to 0.1 s (08af95d, sized from stalls up to 134 ms measured beside a loaded machine)
while the sim bridge kept 0.05 s of sim time. The sim runs in real time beside the policy node, so a stall of the
policy's process is as late there: a 134 ms stall (a 154 ms gap with the 20 ms period) made the simulated robot
crouch, where the robot follows again.
"""

from __future__ import annotations

import numpy as np
import pytest

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets
from impaired_loco.stop_ladder import LadderConfig

from go1_hw_bridge.supervisor import SupervisorConfig

STALL_GAP = 0.154  # s between two commands: the 134 ms stall measured (benchmarks/stall.json) + the 20 ms period


def test_both_bridges_hold_for_the_ladders_one_default():
    simulator = pytest.importorskip("go1_sim_bridge.simulator")  # MuJoCo: not on the robot's computer
    sim = simulator.Go1Simulator("full", "standing")
    assert SupervisorConfig().hold_timeout == LadderConfig().hold_timeout == sim.ladder.config.hold_timeout
    assert SupervisorConfig().command_timeout + LadderConfig().hold_timeout > STALL_GAP


def test_a_policy_stalled_134_ms_is_followed_again_in_the_sim_without_a_crouch():
    simulator = pytest.importorskip("go1_sim_bridge.simulator")
    sim = simulator.Go1Simulator("full", "standing")
    n = spec.NUM_JOINTS
    stand = JointTargets(spec.DEFAULT_JOINT_POS.copy(), np.zeros(n), np.full(n, spec.STAND_KP),
                         np.full(n, spec.STAND_KD), np.zeros(n))
    events = []

    def run(seconds: float) -> None:
        for _ in range(int(round(seconds / spec.PHYSICS_DT))):
            event = sim.step()[1]
            if event is not None:
                events.append(event)

    for _ in range(25):  # half a second of the policy's 50 Hz
        assert sim.set_command(stand) is None
        run(spec.CONTROL_DT)
    run(STALL_GAP - spec.CONTROL_DT)  # the policy stalls: no command for STALL_GAP since the last
    assert sim.set_command(stand) is None
    run(spec.CONTROL_DT)
    print(events)
    assert sim.following and not sim.damping
    assert not any("crouching" in e for e in events), events  # held, then followed: the robot noticed nothing
    assert any("holding" in e for e in events), events  # the gap is past command_timeout: held, not followed
