"""Scenarios (impaired_loco/train/scenarios.py): the curriculum, the fault draws and the condition names."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode
from impaired_loco.train import scenarios


def test_curriculum_levels_follow_the_papers_order():
    assert list(scenarios.level_masks(0)) == [0]
    knees = [j + 1 for j in spec.joint_type_indices("calf")]
    assert list(scenarios.level_masks(1)) == [0] + knees
    assert len(scenarios.level_masks(3)) == 13


def test_curriculum_advances_only_after_window_and_threshold():
    cur = scenarios.Curriculum(thresholds=(1.0, 2.0, 3.0), window=3, min_iterations=5)
    for _ in range(4):
        assert not cur.update(5.0)
    assert cur.update(5.0) and cur.level == 1
    for _ in range(10):
        cur.update(1.5)
    assert cur.level == 1  # 1.5 does not pass the level-1 threshold of 2.0
    state = cur.state_dict()
    other = scenarios.Curriculum(thresholds=(1.0, 2.0, 3.0), window=3, min_iterations=5)
    other.load_state_dict(state)
    assert other.level == 1 and other.average == pytest.approx(1.5)


def test_final_level_draws_all_conditions_about_equally():
    rng = np.random.default_rng(0)
    masks, modes, onset, end = scenarios.draw_scenarios(rng, 26000, 3, 1000, 0.5, 0.02, 0.3, (1.0, 6.0))
    counts = np.bincount(masks, minlength=13)
    assert counts.min() > 0.9 * 2000 and counts.max() < 1.1 * 2000
    assert np.all(modes[masks == 0] == FaultMode.NORMAL) and np.all(onset[masks == 0] == -1)
    faulty = masks > 0
    assert set(np.unique(modes[faulty])) == {FaultMode.ZERO_TORQUE, FaultMode.LOCKED}
    assert 0.4 < np.mean(onset[faulty] == 0) < 0.6 and np.all(onset[faulty] < 750)
    ends = end > 0
    assert np.all(end[~faulty] == -1) and 0.25 < np.mean(ends[faulty]) < 0.35
    duration = end[ends] - np.maximum(onset[ends], 0)
    assert duration.min() >= 50 and duration.max() <= 300  # 1-6 s at 50 Hz


@settings(deadline=None, max_examples=200)
@given(level=st.integers(0, scenarios.NUM_LEVELS - 1),
       error=st.lists(st.floats(0.0, 5.0), min_size=scenarios.NUM_CONDITIONS, max_size=scenarios.NUM_CONDITIONS),
       adaptive=st.floats(0.0, 1.0))
def test_fault_sampler_draws_only_the_levels_faults_and_never_leaves_one_out(level, error, adaptive):
    sampler = scenarios.FaultSampler(adaptive=adaptive, error=np.array(error))
    p = sampler.fault_probabilities(level)
    masks = scenarios.level_masks(level)[1:]
    allowed = np.zeros(scenarios.NUM_CONDITIONS, dtype=bool)
    allowed[scenarios.condition_index(np.repeat(masks, 2), np.tile([FaultMode.ZERO_TORQUE, FaultMode.LOCKED],
                                                                  len(masks)))] = True
    assert np.all(p[~allowed] == 0.0) and p[0] == 0.0  # normal walking is drawn by mask id, not here
    if allowed.any():
        assert p.sum() == pytest.approx(1.0)
        assert np.all(p[allowed] >= (1.0 - adaptive) / allowed.sum() - 1e-12)


def test_fault_sampler_draws_the_hard_fault_more_and_keeps_normal_walkings_share():
    rr_thigh_zero_torque = scenarios.condition_index(np.array([spec.resolve_joint("RR_thigh").index + 1]),
                                                     np.array([FaultMode.ZERO_TORQUE]))[0]
    sampler = scenarios.FaultSampler(adaptive=0.5)
    sampler.update(np.full(500, rr_thigh_zero_torque), np.full(500, 3.0))  # capped at the fall's 1 m/s
    assert sampler.error[rr_thigh_zero_torque] == pytest.approx(1.0, abs=1e-3)
    masks, modes, _, _ = scenarios.draw_scenarios(np.random.default_rng(0), 26000, 3, 1000, 0.5, 0.02,
                                                  sampler=sampler)
    drawn = np.bincount(scenarios.condition_index(masks, modes), minlength=scenarios.NUM_CONDITIONS)
    normal_share = 1 / len(scenarios.level_masks(3))
    assert drawn[0] == pytest.approx(26000 * normal_share, rel=0.05)
    p = sampler.fault_probabilities(3)
    hard = sampler.error[rr_thigh_zero_torque] - 0.2 + sampler.floor  # its cost beyond normal walking's 0.2
    assert p[rr_thigh_zero_torque] == pytest.approx(0.5 / 24 + 0.5 * hard / (hard + 23 * sampler.floor))
    assert drawn[rr_thigh_zero_torque] == pytest.approx(26000 * (1 - normal_share) * p[rr_thigh_zero_torque],
                                                        rel=0.05)
    assert drawn[1:].min() > 0.8 * 26000 * (1 - normal_share) * 0.5 / 24
    other = scenarios.FaultSampler()
    other.load_state_dict(sampler.state_dict())
    assert np.array_equal(other.error, sampler.error)


def test_condition_names_follow_the_sampler_index():
    """The report's names and the sampler's index agree for every joint and mode (and normal is 0)."""
    assert scenarios.CONDITION_NAMES[0] == "normal" and len(scenarios.CONDITION_NAMES) == scenarios.NUM_CONDITIONS
    for j, joint in enumerate(spec.JOINT_SHORT_NAMES):
        for mode, word in ((FaultMode.ZERO_TORQUE, "zero_torque"), (FaultMode.LOCKED, "locked")):
            (index,) = scenarios.condition_index(np.array([j + 1]), np.array([mode]))
            assert scenarios.CONDITION_NAMES[index] == f"{joint} {word}"
