"""The evaluation's metrics (impaired_loco/train/episodes.py) on hand-made traces: latency, recovery, false alarms,
percentiles, and what a fall does to each."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from impaired_loco.train import episodes as ep

DT = 0.02
HOLD = int(round(ep.CORRECT_FOR_S / DT))  # 13 steps
SETTLE = int(round(ep.SETTLE_S / DT))  # 50 steps


def traces(truth: np.ndarray, reported: np.ndarray, fall_step: list[int] | None = None) -> ep.Traces:
    """Traces of (T, N) status classes; `fall_step` per episode (-1: no fall)."""
    t, n = truth.shape
    falls = np.full(n, -1) if fall_step is None else np.asarray(fall_step)
    return ep.Traces(DT, np.zeros((t, n, 3)), falls, truth, reported, reported.copy(), True)


def fault_episode(steps: int, onset: int, joint: int, end: int | None = None) -> np.ndarray:
    truth = np.zeros(steps, dtype=np.int64)
    truth[onset:end] = joint
    return truth


def test_first_held_needs_the_whole_hold_and_starts_where_the_run_starts():
    hit = np.array([1, 1, 0, 1, 1, 1, 0], dtype=bool)
    assert ep.first_held(hit, 0, 2) == 0
    assert ep.first_held(hit, 1, 2) == 3
    assert ep.first_held(hit, 0, 3) == 3
    assert ep.first_held(hit, 0, 4) is None


def test_detection_latency_is_the_onset_to_the_first_held_correct_diagnosis():
    truth = fault_episode(200, 50, 5)
    reported = np.zeros(200, dtype=np.int64)
    reported[55:58] = 5  # a flicker shorter than the hold does not count
    reported[60:] = 5
    tr = traces(truth[:, None], reported[:, None])
    assert ep.detection_latency(tr, 0, 50) == pytest.approx(10 * DT)


def test_a_wrong_joint_or_no_diagnosis_is_never_detected():
    truth = fault_episode(200, 50, 5)[:, None]
    assert ep.detection_latency(traces(truth, np.full((200, 1), 4)), 0, 50) == np.inf
    assert ep.detection_latency(traces(truth, np.zeros((200, 1), dtype=np.int64)), 0, 50) == np.inf


def test_a_diagnosis_that_only_comes_after_the_fall_is_no_detection():
    truth = fault_episode(200, 50, 5)[:, None]
    reported = np.zeros((200, 1), dtype=np.int64)
    reported[100:] = 5
    assert ep.detection_latency(traces(truth, reported), 0, 50) == pytest.approx(50 * DT)
    assert ep.detection_latency(traces(truth, reported, [90]), 0, 50) == np.inf


def test_recovery_is_the_end_to_the_first_held_normal():
    onset, end = 50, 150
    truth = fault_episode(300, onset, 5, end)[:, None]
    reported = np.zeros((300, 1), dtype=np.int64)
    reported[60:170] = 5
    assert ep.recovery_time(traces(truth, reported), 0, onset, end) == pytest.approx(20 * DT)


def test_a_fault_never_diagnosed_is_never_recovered_from_not_at_once():
    onset, end = 50, 150
    truth = fault_episode(300, onset, 5, end)[:, None]
    silent = np.zeros((300, 1), dtype=np.int64)  # "normal" throughout: before the fix this read 0.0 s
    assert ep.recovery_time(traces(truth, silent), 0, onset, end) == np.inf
    late = silent.copy()
    late[end - HOLD + 1:end + 5] = 5  # the hold completes only after the fault ended
    assert ep.recovery_time(traces(truth, late), 0, onset, end) == np.inf
    just_in_time = silent.copy()
    just_in_time[end - HOLD:end + 5] = 5
    assert ep.recovery_time(traces(truth, just_in_time), 0, onset, end) == pytest.approx(5 * DT)


def test_a_fallen_robot_does_not_recover():
    onset, end = 50, 150
    truth = fault_episode(300, onset, 5, end)[:, None]
    reported = np.zeros((300, 1), dtype=np.int64)
    reported[60:150] = 5
    assert ep.recovery_time(traces(truth, reported), 0, onset, end) == 0.0
    assert ep.recovery_time(traces(truth, reported, [120]), 0, onset, end) == np.inf


def test_false_alarms_count_named_joints_in_normal_steps_after_the_start_up():
    truth = np.zeros((200, 2), dtype=np.int64)
    truth[100:, 1] = 3  # episode 1: a fault from step 100; its steps before that are normal walking
    reported = np.zeros((200, 2), dtype=np.int64)
    reported[10:20, 0] = 7  # inside the start-up: not counted
    reported[60:64, 0] = 7
    reported[70:75, 1] = 2
    reported[120:, 1] = 3
    fa, steps = ep.false_alarm_steps(traces(truth, reported))
    assert (fa, steps) == (4 + 5, (200 - SETTLE) + (100 - SETTLE))


def test_steps_after_a_fall_are_wrong_not_normal_walking():
    truth = np.zeros((200, 1), dtype=np.int64)
    reported = np.zeros((200, 1), dtype=np.int64)
    assert ep.false_alarm_steps(traces(truth, reported)) == (0, 200 - SETTLE)
    # The fall in step 150: its own step was diagnosed standing; the 49 after it count as wrong.
    assert ep.false_alarm_steps(traces(truth, reported, [150])) == (49, 200 - SETTLE)
    tr = traces(truth, reported, [150])
    assert tr.correct()[:151, 0].all() and not tr.correct()[151:, 0].any()
    assert tr.fallen.tolist() == [True]


def test_the_planned_status_runs_from_the_onset_to_before_the_end():
    spec = ep.EpisodeSet.concat([ep.episodes("normal", 1), ep.episodes("fault", 1, mask=5, onset=3),
                                 ep.episodes("ends", 1, mask=2, onset=2, end=5),
                                 ep.episodes("at reset", 1, mask=7, onset=0)])
    plan = ep.planned_status(spec, 7)
    assert plan[:, 0].tolist() == [0] * 7
    assert plan[:, 1].tolist() == [0, 0, 0, 5, 5, 5, 5]
    assert plan[:, 2].tolist() == [0, 0, 2, 2, 2, 0, 0]
    assert plan[:, 3].tolist() == [7] * 7


def test_a_fault_episode_that_fell_adds_no_normal_walking():
    # A fault from step 60 and a fall in step 120: run_episodes keeps the plan (the fault) after the fall, not the
    # restart's fault-free start, so the episode has normal steps only before its onset, and those were right.
    spec = ep.episodes("fault", 1, mask=5, onset=60)
    tr = traces(ep.planned_status(spec, 300), np.zeros((300, 1), dtype=np.int64), [120])
    assert ep.false_alarm_steps(tr) == (0, 60 - SETTLE)
    assert tr.correct()[:60, 0].all() and not tr.correct()[60:, 0].any()
    # A normal episode that falls stays a normal one: every step after its fall is a false alarm.
    normal = traces(np.zeros((300, 1), dtype=np.int64), np.zeros((300, 1), dtype=np.int64), [120])
    assert ep.false_alarm_steps(normal) == (300 - 121, 300 - SETTLE)


def test_select_keeps_each_episodes_fall():
    truth = np.zeros((10, 3), dtype=np.int64)
    tr = traces(truth, truth.copy(), [-1, 4, 7]).select(np.array([2, 0]))
    assert tr.fall_step.tolist() == [7, -1] and tr.truth.shape == (10, 2)


def test_percentiles_rank_never_as_the_slowest_without_interpolating_towards_it():
    values = [0.2, 0.3, 0.4, 0.5, np.inf]
    assert ep.percentile(values, 50) == 0.4
    assert ep.percentile(values, 90) == np.inf
    assert ep.percentile([0.2, 0.3, 0.4, 0.5], 50) == 0.4  # "higher": a value that occurred, the slower one
    assert np.isnan(ep.percentile([], 50))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 2), min_size=60, max_size=120), st.integers(-1, 119))
def test_a_fall_never_improves_a_metric(reported, fall):
    steps = len(reported)
    truth = fault_episode(steps, 10, 1, 40)[:, None]
    rep = np.asarray(reported)[:, None]
    fall = min(fall, steps - 1)
    standing, fallen = traces(truth, rep), traces(truth, rep, [fall])
    assert fallen.correct().sum() <= standing.correct().sum()
    assert ep.detection_latency(fallen, 0, 10) >= ep.detection_latency(standing, 0, 10)
    assert ep.recovery_time(fallen, 0, 10, 40) >= ep.recovery_time(standing, 0, 10, 40)
    fa_fallen, n_fallen = ep.false_alarm_steps(fallen)
    fa_standing, n_standing = ep.false_alarm_steps(standing)
    assert n_fallen == n_standing and fa_fallen >= fa_standing


@pytest.mark.slow
def test_run_episodes_records_the_plan_the_env_follows_and_keeps_it_after_a_fall(random_bundle):
    from impaired_loco import policy_bundle

    bundle = policy_bundle.PolicyBundle.load(random_bundle, backend="onnxruntime")
    # Joints at 5 % of their stiffness fold within a few steps: those episodes fall after their onset, and the
    # env's restart would show a fault-free start; the last episode stands and has its fault end.
    spec = ep.EpisodeSet.concat([ep.episodes("falls", 2, mask=5, onset=5, end=80, kp_scale=0.05),
                                 ep.episodes("falls normal", 1, kp_scale=0.05),
                                 ep.episodes("stands", 1, mask=3, onset=10, end=40)])
    tr = ep.run_episodes(bundle, spec, "training", 7, 2.0, progress=False)
    assert (tr.fall_step[:3] > 5).all() and tr.fall_step[3] == -1
    assert (tr.truth == ep.planned_status(spec, len(tr.truth))).all()
    assert (tr.velocity[tr.fall_step[0] + 1:, 0] == 0).all()
