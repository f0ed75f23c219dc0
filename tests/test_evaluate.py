"""The evaluation (impaired_loco/train/evaluate.py): Table I's figures and the estimator's from hand-made traces,
the summary's stored marks, writing only when asked, and the suites' plumbing on a tiny evaluation."""

import json

import numpy as np
import pytest

from impaired_loco import policy_bundle
from impaired_loco.train import episodes as ep
from impaired_loco.train import evaluate

DT = 0.02
DELAY = 10  # control steps from a change of status to the diagnosis of it, in the hand-made estimator


def hand_made(table: ep.EpisodeSet, recovery: ep.EpisodeSet, fall_step: dict[int, int] | None = None) -> ep.Traces:
    """Traces of an estimator that names the true status DELAY steps late, and a robot walking at the command
    (standing still from a fall on)."""
    spec = ep.EpisodeSet.concat([table, recovery])
    steps = evaluate.control_steps(evaluate.EPISODE_S)
    truth = ep.planned_status(spec, steps)
    reported = np.zeros_like(truth)
    reported[DELAY:] = truth[:-DELAY]
    falls = np.full(len(spec), -1)
    for i, t in (fall_step or {}).items():
        falls[i] = t
    velocity = np.zeros((steps, len(spec), 3))
    velocity[..., 0] = evaluate.COMMAND[0]
    for i, t in (fall_step or {}).items():
        velocity[t + 1:, i] = 0.0
    return ep.Traces(DT, velocity, falls, truth, reported, reported.copy(), True)


def test_a_late_but_right_estimator_reads_as_its_delay_everywhere():
    table, recovery = evaluate.table_episodes(2)
    res = evaluate.table_figures(hand_made(table, recovery), table, recovery)
    est = res["estimator"]
    assert res["normal_rmse"] == 0.0 and res["fault_max_rmse"] == 0.0 and res["falls"] == 0
    assert est["detection_latency_p50_s"] == est["detection_latency_p90_s"] == pytest.approx(DELAY * DT)
    assert est["recovery_max_s"] == pytest.approx(DELAY * DT) and est["recovery_never"] == 0
    assert est["undetected_episodes"] == 0 and est["false_alarm_steps"] == 0
    # Accuracy counts from 0.5 s after the onset, when the 10-step delay is long over.
    assert est["accuracy"] == 1.0 and est["accuracy_normal"] == 1.0


def test_a_fault_never_diagnosed_is_reported_as_never_recovered_not_as_0_s():
    table, recovery = evaluate.table_episodes(1)
    tr = hand_made(table, recovery)
    # The first recovery episode (FL_hip zero torque): the estimator keeps saying normal through its fault.
    first = len(table)
    tr.reported[:, first] = 0
    est = evaluate.table_figures(tr, table, recovery)["estimator"]
    assert est["recovery_never"] == 1 and est["recovery_max_s"] is None  # JSON null, EVAL.md "never"
    assert est["recovery_by_condition_max_s"][recovery.label[0]] is None
    other = recovery.label[evaluate.RECOVERY_EPISODES]  # the next condition's
    assert est["recovery_by_condition_max_s"][other] == pytest.approx(DELAY * DT)
    assert est["recovery_p50_s"] == pytest.approx(DELAY * DT)


def test_a_fall_counts_against_the_estimator_and_the_tracking():
    table, recovery = evaluate.table_episodes(1)
    labels = list(table.label)
    normal, fault = labels.index("normal"), labels.index("FR_thigh locked")
    onset = evaluate.control_steps(evaluate.ONSET_S)
    steps = evaluate.control_steps(evaluate.EPISODE_S)
    fall = onset + 100
    res = evaluate.table_figures(hand_made(table, recovery, {normal: fall, fault: fall}), table, recovery)
    rows = {r["condition"]: r for r in res["rows"]}
    assert res["falls"] == 2 and rows["normal"]["falls"] == rows["FR_thigh locked"]["falls"] == 1
    # Standing still after the fall: RMSE over the window [onset, end) of a 1 m/s command.
    assert rows["normal"]["rmse"] == pytest.approx(np.sqrt((steps - fall - 1) / (steps - onset)), abs=1e-4)
    # Every step after the fall is a wrong diagnosis, in the accuracy and as a false alarm.
    settle = evaluate.control_steps(ep.SETTLE_S)
    assert rows["normal"]["estimator_accuracy"] == pytest.approx((fall + 1 - settle) / (steps - settle), abs=1e-4)
    acc_from = onset + evaluate.control_steps(evaluate.ACCURACY_FROM_S)
    assert rows["FR_thigh locked"]["estimator_accuracy"] == pytest.approx(
        (fall + 1 - acc_from) / (steps - acc_from), abs=1e-4)
    est = res["estimator"]
    assert est["false_alarm_steps"] == steps - fall - 1
    # The fault episode's steps after its fall are not normal walking: only the normal episodes' steps and every
    # episode's steps before its onset are.
    assert est["normal_steps"] == len(table) * (onset - settle) + (steps - onset)


def test_each_rows_paper_figures_are_table_is():
    table, recovery = evaluate.table_episodes(1)
    rows = evaluate.table_figures(hand_made(table, recovery), table, recovery)["rows"]
    assert {r["condition"]: r["paper"] for r in rows if r["paper"]} == {
        name: row for name, row in evaluate.PAPER_TABLE_I.items() if name in {r["condition"] for r in rows}}


def test_the_summary_says_which_results_are_stored_not_run_now():
    table = {"seed": 2000, "normal_rmse": 0.05, "fault_avg_rmse": 0.09, "fault_max_rmse": 0.2,
             "worst_condition": "FR_thigh locked", "falls": 0, "episodes": 250, "estimator_accuracy": 0.999,
             "estimator": None}
    res = {"bundle": "b", "table": {"full": table}, "grid": {"passed": 68, "cells": 75, "seeds": [0, 1, 2]}}
    line = evaluate._summary(res, ("table",))
    assert "grid 68/75 (seeds 0, 1, 2, stored from an earlier run, not run now)" in line
    assert "stored" not in evaluate._summary(res, ("table", "grid"))
    assert "seed 2000, stored" in evaluate._summary(res, ("grid",))


@pytest.mark.slow
def test_the_evaluation_writes_into_the_bundle_only_when_asked(random_bundle, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(evaluate, "EPISODE_S", 3.0)
    monkeypatch.setattr(evaluate, "RECOVERY_END_S", 2.5)
    monkeypatch.setattr(evaluate, "RECOVERY_EPISODES", 1)
    bundle = random_bundle
    before = sorted(p.name for p in bundle.iterdir())
    assert evaluate.main(["table", str(bundle), "--episodes", "1", "--no-progress"]) == 0
    assert sorted(p.name for p in bundle.iterdir()) == before
    out = capsys.readouterr().out
    assert "seed 2000" in out and "wrote nothing" in out
    assert evaluate.main(["table", str(bundle), "--episodes", "1", "--no-progress", "--out", str(tmp_path / "o")]) == 0
    assert sorted(p.name for p in bundle.iterdir()) == before
    written = json.loads((tmp_path / "o" / bundle.name / "eval.json").read_text())
    assert written["table"]["full"]["seed"] == 2000
    # EVAL.md's paper column is evaluate.PAPER_TABLE_I's.
    text = (tmp_path / "o" / "EVAL.md").read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith("| RR_thigh zero_torque |")]
    assert len(rows) == 1 and rows[0].endswith("| 0.1959 | 1.0320 |")


def test_evaluation_covers_all_conditions_and_writes_table(random_bundle, tmp_path, monkeypatch):
    # Short episodes and a small grid: the suites' plumbing, not the policy's figures.
    monkeypatch.setattr(evaluate, "EPISODE_S", 3.0)
    monkeypatch.setattr(evaluate, "RECOVERY_END_S", 2.5)
    monkeypatch.setattr(evaluate, "RECOVERY_EPISODES", 1)
    monkeypatch.setattr(evaluate, "COMMANDS", {"lateral 0.3": (0.0, 0.3, 0.0)})
    monkeypatch.setattr(evaluate, "GRID_AXES", {"joint_damping": [2.0], "latency_ms": [20.0]})
    monkeypatch.setattr(evaluate, "GRID_CONDITIONS", ["normal", "FL_calf zero_torque"])
    bundle = policy_bundle.PolicyBundle.load(random_bundle)
    result = evaluate.evaluate_all(bundle, evaluate.SUITES, episodes=1, seed=0, progress=False, grid_seeds=(7, 8))
    table = result["table"]["full"]
    assert len(table["rows"]) == 25 and result["table"]["training"]["variant"] == "training"
    assert {r["condition"] for r in table["rows"]} >= {"normal", "FL_calf zero_torque", "RR_hip locked"}
    for key in ("normal_rmse", "fault_avg_rmse", "fault_max_rmse", "falls", "estimator_accuracy"):
        assert key in table
    # An untrained policy does not walk: its RMSE is about the whole 1 m/s command.
    assert table["normal_rmse"] > 0.5
    est = table["estimator"]
    assert est["normal_steps"] > 0 and 0 <= est["false_alarm_steps"] <= est["normal_steps"]
    assert len(est["accuracy_locked_hips"]) == 4 and len(est["recovery_by_condition_max_s"]) == 24
    commands = result["commands"]
    assert len(commands["rows"]) == 1 + 24 and commands["rows"][0]["command"] == [0.0, 0.3, 0.0]
    assert all(r["condition"].endswith("@ 0.4") for r in commands["rows"][1:])
    grid = result["grid"]
    assert grid["cells"] == 4 and len(grid["rows"][0]["rmse"]) == 2 and grid["passed"] == 0
    assert grid["seeds"] == [7, 8]  # the grid's own seeds, not seed + k
    plots = evaluate.plot_traces([table], tmp_path)
    evaluate.write_markdown([result], tmp_path / "EVAL.md", plots)
    assert all(p.stat().st_size > 0 for p in plots)
    text = (tmp_path / "EVAL.md").read_text()
    assert "FL_calf zero_torque" in text and "Robustness grid" in text and "lateral 0.3" in text


def test_a_suite_without_a_table_on_unseen_seeds_is_refused_before_any_episode(tmp_path, monkeypatch, capsys):
    """The summary and EVAL.md stand on a Table I: without one where the results go, a suite is refused up front
    (it ran the whole suite, then refused)."""
    monkeypatch.setattr(evaluate, "evaluate_all", lambda *a, **k: pytest.fail("episodes ran before the refusal"))
    with pytest.raises(SystemExit) as refused:
        evaluate.main(["commands", "go1_fault_aware", "--seed", "2000", "--out", str(tmp_path), "--no-progress"])
    assert refused.value.code == 2
    assert "no Table I results on unseen seeds" in capsys.readouterr().err
