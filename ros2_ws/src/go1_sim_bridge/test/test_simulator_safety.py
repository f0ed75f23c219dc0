"""The sim bridge applies the stack's safety caps (impaired_loco.safety, shared with the hardware bridge):
arbitrary commands (Hypothesis) never reach the simulated motors beyond the caps, never make the physics
diverge, and a NaN is refused as on the robot."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from go1_sim_bridge.simulator import Go1Simulator

from impaired_loco import robot_spec as spec
from impaired_loco.command import JointTargets

N = spec.NUM_JOINTS
WILD = st.one_of(st.floats(-50.0, 50.0), st.sampled_from([0.0, 1e6, 1e30, 1e300, -1e6, 300.0]))
ARRAYS = st.lists(WILD, min_size=N, max_size=N).map(lambda v: np.array(v, dtype=np.float64))
COMMANDS = st.builds(JointTargets, ARRAYS, ARRAYS, ARRAYS.map(np.abs), ARRAYS.map(np.abs), ARRAYS)


@pytest.fixture(scope="module")
def sim() -> Go1Simulator:
    return Go1Simulator(model_variant="training", initial_pose="standing", command_timeout=10.0)


def within_caps(sim: Go1Simulator, targets) -> None:
    q, _, kp, kd, tau = targets[:5] if isinstance(targets, tuple) else (
        targets.q, targets.dq, targets.kp, targets.kd, targets.tau)
    assert np.all(kp <= sim.limits.kp_max) and np.all(kd <= sim.limits.kd_max)
    pulled = kp > 0.0  # a position target under kp = 0 (the simulator's own damping) acts on nothing
    assert np.all(q[pulled] >= sim.limits.position_lower[pulled]) and np.all(q[pulled] <= sim.limits.position_upper[pulled])
    assert np.all(np.abs(tau) <= sim.limits.torque_limit)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(command=COMMANDS)
def test_any_command_is_capped_and_never_diverges(sim, command):
    divergences = sim.divergences
    assert sim.set_command(command) is None
    within_caps(sim, sim._command)
    within_caps(sim, sim._effective)  # what the motors act on (it once took the command before its caps)
    for _ in range(5):
        state, _ = sim.step()
        within_caps(sim, sim._effective)
        assert np.all(np.isfinite(state.q)) and np.all(np.abs(state.tau) <= spec.TORQUE_LIMIT + 1e-9)
    assert sim.divergences == divergences  # kd 1e300 used to reset the robot ~190 times
    sim._reset_pose()


def test_a_rogue_gain_flood_does_not_flip_the_robot():
    sim = Go1Simulator(model_variant="training", initial_pose="standing", command_timeout=10.0)
    rogue = JointTargets.hold(spec.DEFAULT_JOINT_POS, 1e6, 1e6)
    for _ in range(250):  # one second
        sim.set_command(rogue)
        state, _ = sim.step()
    assert sim.divergences == 0 and sim.capped_commands == 250
    assert state.base_pos[2] > spec.FALL_HEIGHT


def test_only_caps_that_change_the_torque_are_counted():
    sim = Go1Simulator(model_variant="training", initial_pose="lying", command_timeout=10.0)
    assert sim.set_command(JointTargets.damping()) is None  # q zeros, outside the calf's range, but kp = 0
    assert sim.set_command(JointTargets.passive(spec.LYING_JOINT_POS)) is None
    assert sim.capped_commands == 0
    assert sim.set_command(JointTargets.hold(np.zeros(N), 35.0, 0.5)) is None  # a calf target of 0 rad, followed
    assert sim.capped_commands == 1


def test_nan_is_refused_as_on_the_robot():
    sim = Go1Simulator(model_variant="training", initial_pose="standing", command_timeout=10.0)
    bad = JointTargets.hold(spec.DEFAULT_JOINT_POS, 35.0, 0.5)
    bad.q[5] = np.nan
    assert "FL_calf" in sim.set_command(bad)
    state, _ = sim.step()
    assert state.damping
