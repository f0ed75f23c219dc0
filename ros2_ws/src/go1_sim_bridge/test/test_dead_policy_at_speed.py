"""The policy dies while the simulated Go1 walks at 1.0 m/s: the bridge's stop ladder halts it on its feet.

Issue 25: SIGKILL of the policy node at 1.0 m/s, and the bridge's timeout dropped the robot into damping at speed
(pitched to 56 degrees, trunk down to 0.125 m). Here the shipped policy walks the sim bridge's simulator (the
bridge's default 'full' model) as the policy node would, then its commands stop at four points of the gait; the
simulator runs on alone through impaired_loco.stop_ladder.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from go1_sim_bridge.simulator import Go1Simulator
from impaired_loco import robot_spec as spec
from impaired_loco.attitude import tilt
from impaired_loco.command import JointTargets
from impaired_loco.observation import ObservationPipeline, action_to_target
from impaired_loco.stop_ladder import Rung

pytestmark = pytest.mark.slow
SPEED = np.array([1.0, 0.0, 0.0])  # m/s forward, the case
WALK_STEPS = 150  # policy steps (3 s) before the commands stop: the robot is at speed
# With damping at the timeout this model pitched to 72 degrees; crouching to a stop, 24-42 over six gait phases.
MAX_TILT = math.radians(45.0)
STOPPED = 0.05  # m/s: the trunk's horizontal speed when the ladder starts lying it down


def walk(bundle, sim: Go1Simulator, steps: int) -> float:
    """What the policy node does at 50 Hz; returns the mean forward speed over the last second."""
    pipeline = ObservationPipeline(num_envs=1)
    speeds = []
    for _ in range(steps):
        s = sim.state()
        obs = pipeline.observe(s.q[None], s.dq[None], s.gyro[None], s.quat_wxyz[None], s.foot_force[None], SPEED[None])
        out = bundle.act(obs[0], pipeline.history[0])
        pipeline.record_action(out.action[None])
        n = spec.NUM_JOINTS
        assert sim.set_command(JointTargets(action_to_target(out.action), np.zeros(n), bundle.kp.copy(),
                                            bundle.kd.copy(), np.zeros(n))) is None
        for _ in range(spec.CONTROL_DECIMATION):
            s, _ = sim.step()
        speeds.append(s.base_lin_vel[0])
    return float(np.mean(speeds[-50:]))


@pytest.mark.parametrize("phase", range(4))
def test_a_dead_policy_at_1_m_s_stops_the_robot_on_its_feet_then_lies_it_down(bundle, phase):
    sim = Go1Simulator("full", "standing")
    speed = walk(bundle, sim, WALK_STEPS + 3 * phase)  # the commands stop at another point of the gait each time
    assert speed > 0.8, f"the policy walked at {speed:.2f} m/s only"
    t_kill, events = sim.time, []
    worst, lowest, speed_at_lie_down, s = 0.0, math.inf, None, sim.state()
    end = t_kill + sim.command_timeout + sim.ladder.config.to_damping() + 0.5
    while sim.time < end:
        s, event = sim.step()
        if event is not None:
            events.append(event)
        worst = max(worst, float(tilt(s.quat_wxyz)))
        if sim.ladder.rung is not Rung.LIE_DOWN and not s.damping:
            lowest = min(lowest, float(s.base_pos[2]))
        elif speed_at_lie_down is None:
            speed_at_lie_down = float(np.hypot(*s.base_lin_vel[:2]))
    report = (f"phase {phase}: tilt up to {math.degrees(worst):.0f} deg, trunk down to {lowest:.3f} m before lying "
              f"down, {speed_at_lie_down} m/s when lying down began; {events}")
    print(report)
    assert worst <= MAX_TILT, report  # did not fall over
    assert lowest >= 0.09, report  # on its feet in the crouch (trunk ~0.11 m), not on its belly
    assert speed_at_lie_down is not None and speed_at_lie_down <= STOPPED, report  # stopped before lying down
    assert s.damping and float(np.hypot(*s.base_lin_vel[:2])) <= STOPPED, report  # and ends in damping, still
    assert [e.split(":")[0] for e in events] == [
        f"last command is {sim.command_timeout:.3f} s old (timeout {sim.command_timeout} s)",
        "commands still late", "no commands", "lying down done"], report  # one line per rung
    assert sim.divergences == 0
