"""The simulator ends timed faults itself, from onset + duration, with no fault manager left to clear them."""

import math

import numpy as np
import pytest

from go1_sim_bridge.simulator import Go1Simulator, JointTargets
from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode, fault_expiry

N = spec.NUM_JOINTS
FL_CALF = spec.resolve_joint("FL_calf").index


@pytest.fixture
def sim() -> Go1Simulator:
    return Go1Simulator("training", "standing", command_timeout=10.0)


def _zero_torque_fl_calf():
    mode, lock = np.zeros(N, dtype=np.uint8), np.full(N, np.nan)
    mode[FL_CALF] = FaultMode.ZERO_TORQUE
    return mode, lock


def _timed(duration: float, elapsed: float, now: float) -> np.ndarray:
    d, e = np.zeros(N), np.zeros(N)
    d[FL_CALF], e[FL_CALF] = duration, elapsed
    return fault_expiry(d, e, now)


def test_a_timed_fault_ends_at_its_duration_without_another_message(sim):
    cmd = JointTargets(spec.DEFAULT_JOINT_POS + 0.05, np.zeros(N), np.full(N, spec.STAND_KP),
                       np.full(N, spec.STAND_KD), np.zeros(N))
    sim.set_command(cmd)
    assert sim.set_faults(*_zero_torque_fl_calf(), _timed(0.2, 0.0, sim.time)) is None
    events = []
    while sim.time < 0.19:
        state, event = sim.step()
        assert state.tau[FL_CALF] == 0.0
        events.append(event)
    while sim.time < 0.21:
        state, event = sim.step()
        events.append(event)
    assert sim.active_fault_count() == 0 and state.tau[FL_CALF] != 0.0
    ended = [e for e in events if e and "fault duration over" in e]
    assert len(ended) == 1 and "FL_calf" in ended[0]


def test_a_fault_whose_time_is_already_up_is_not_taken(sim):
    # A late repeat of /faults (or one read from a bag) for a fault that ended.
    assert sim.set_faults(*_zero_torque_fl_calf(), _timed(1.0, 1.5, sim.time)) is None
    assert sim.active_fault_count() == 0


def test_an_untimed_fault_stays(sim):
    sim.set_faults(*_zero_torque_fl_calf(), _timed(0.0, 100.0, sim.time))
    for _ in range(100):
        sim.step()
    assert sim.active_fault_count() == 1


def test_fault_expiry_rejects_bad_arrays():
    with pytest.raises(ValueError, match="finite and >= 0"):
        fault_expiry(np.full(N, -1.0), np.zeros(N), 0.0)
    with pytest.raises(ValueError, match="onsets"):
        fault_expiry(np.zeros(N), np.full(N, math.nan), 0.0)
    with pytest.raises(ValueError, match="entries"):
        fault_expiry(np.zeros(3), np.zeros(3), 0.0)
