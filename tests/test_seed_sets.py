"""Seed sets (impaired_loco/train/seed_sets.py): selection and report kept apart, and the evaluation refusing to
report on a seed the bundle's selection saw."""

import json

import pytest

from impaired_loco import policy_bundle
from impaired_loco.train import evaluate, fall_screen, seed_sets

SHIPPED = ("go1_fault_aware", "go1_baseline", "go1_normal_only")


def seeds(**overrides) -> dict:
    d = {"selection": {"evaluation": [10, 11], "grid": [12, 13, 14], "fall_screen": [15, 16]},
         "report": {"evaluation": [20], "grid": [21, 22, 23], "fall_screen": [24, 25]}}
    for key, value in overrides.items():
        part, suite = key.split("__")
        d[part][suite] = value
    return d


def test_disjoint_sets_load():
    rs = seed_sets.RecipeSeeds.from_dict(seeds())
    assert rs.report.evaluation == (20,) and rs.selection.grid == (12, 13, 14)
    assert rs.selection.seeds().isdisjoint(rs.report.seeds())


@pytest.mark.parametrize("overrides, message", [
    ({"report__evaluation": [11]}, "seed 11 is in selection.evaluation and in report.evaluation"),
    ({"report__grid": [21, 22, 15]}, "seed 15 is in selection.fall_screen and in report.grid"),
    ({"selection__grid": [10, 13]}, "seed 10 is in selection.evaluation and in selection.grid"),
    ({"report__fall_screen": [24, 20]}, "seed 20 is in report.evaluation and in report.fall_screen"),
    ({"selection__fall_screen": [15, 15]}, "listed twice"),
    ({"report__grid": [21, "22"]}, "expected a list of seeds"),
    ({"report__grid": [21, -1]}, "expected a list of seeds"),
    ({"report__evaluation": [20, 26]}, "the report is one batch, one seed"),
    ({"selection__grid": []}, "each need at least one seed"),
])
def test_overlapping_or_malformed_sets_are_refused_at_load(overrides, message):
    with pytest.raises(seed_sets.SeedError, match=message):
        seed_sets.RecipeSeeds.from_dict(seeds(**overrides))


def test_an_unknown_suite_is_refused():
    d = seeds()
    d["report"]["terrain"] = [30]
    with pytest.raises(seed_sets.SeedError, match="unknown key"):
        seed_sets.RecipeSeeds.from_dict(d)


def test_the_shipped_bundles_record_their_selection_and_report_on_fresh_seeds():
    meta = policy_bundle.PolicyBundle.load("go1_fault_aware", backend="onnxruntime").metadata
    seen = seed_sets.selection_seeds(meta)
    # docs/training.md: evaluation seeds 0-2 (their grids 0-4), grid seeds 3 and 6 (3-8), screens 21, 33, 44, 55.
    assert set(seen.evaluation) == {0, 1, 2} and set(seen.grid) == set(range(9))
    assert set(seen.fall_screen) == {21, 33, 44, 55}
    for name in SHIPPED:
        meta = json.loads((policy_bundle.POLICIES_DIR / name / policy_bundle.METADATA_FILE).read_text())
        report, seen = seed_sets.report_seeds(meta), seed_sets.selection_seeds(meta)
        assert report == seed_sets.DEFAULT_REPORT
        assert seen is not None and report.seeds().isdisjoint(seen.seeds())


@pytest.mark.parametrize("main, argv, what", [
    (evaluate.main, ["table", "go1_fault_aware", "--seed", "0"], "evaluation seed(s) 0"),
    (evaluate.main, ["grid", "go1_fault_aware", "--grid-seeds", "2001", "4"], "grid seed(s) 4"),
    (evaluate.main, ["all", "go1_fault_aware", "--seed", "2000", "--grid-seeds", "3", "6", "8"],
     "grid seed(s) 3, 6, 8"),
    (fall_screen.main, ["go1_fault_aware", "--seeds", "2004", "21"], "fall screen seed(s) 21"),
], ids=["table", "grid", "grid-of-all", "fall-screen"])
def test_a_seed_the_selection_saw_is_refused_with_one_line(main, argv, what, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and what in err[0] and "took part in the bundle's selection" in err[0]


@pytest.mark.parametrize("main, argv", [
    (evaluate.main, ["table", "go1_baseline", "--seed", "2001", "--write-bundles"]),
    (fall_screen.main, ["go1_baseline", "--seeds", "2005", "--write-bundles"]),
], ids=["evaluate", "fall_screen"])
def test_the_stored_record_is_written_on_the_report_seeds_only(main, argv, capsys):
    assert main(argv) == 2
    assert "on its report_seeds only" in capsys.readouterr().err


def test_a_bundle_without_a_record_is_evaluated_on_the_default_report_seeds():
    meta = {"name": "candidate"}
    seed_sets.check_unseen(meta, [0, 1, 2], "evaluation")  # nothing recorded: nothing to refuse
    assert seed_sets.report_seeds(meta) is None and seed_sets.DEFAULT_REPORT.evaluation == (2000,)


def stored(table_seed: int, grid_seeds: list[int]) -> dict:
    return {"bundle": "b", "table": {"full": {"seed": table_seed}, "training": {"seed": table_seed}},
            "commands": {"seed": table_seed}, "grid": {"seeds": grid_seeds}}


def test_stored_results_on_seeds_the_selection_saw_are_left_out():
    meta = {"name": "b", "selection_seeds": {"evaluation": [0], "grid": [0, 1, 2], "fall_screen": [21]}}
    kept, left_out = evaluate.without_seen(meta, stored(2000, [1, 2001]))
    assert set(kept) == {"bundle", "table", "commands"} and set(left_out) == {"grid"}
    assert "stored grid seed(s) 1 took part in the bundle's selection" in left_out["grid"]
    kept, left_out = evaluate.without_seen(meta, stored(0, [2001]))
    assert set(kept) == {"bundle", "grid"} and set(left_out) == {"table", "commands"}
    assert evaluate.without_seen({"name": "b"}, stored(0, [0])) == (stored(0, [0]), {})  # nothing recorded


def test_eval_md_refuses_another_bundles_stored_table_on_seen_seeds_before_running_anything(
        random_bundle, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(policy_bundle, "POLICIES_DIR", tmp_path)  # random_bundle is tmp_path/rand
    report = seed_sets.DEFAULT_REPORT.to_dict()
    bundle = random_bundle
    meta_path = bundle / policy_bundle.METADATA_FILE
    meta_path.write_text(json.dumps({**json.loads(meta_path.read_text()), "report_seeds": report}))
    other = tmp_path / "other"
    other.mkdir()
    (other / policy_bundle.METADATA_FILE).write_text(json.dumps(
        {"name": "other", "selection_seeds": {"evaluation": [0], "grid": [], "fall_screen": []},
         "report_seeds": report}))
    (other / "eval.json").write_text(json.dumps(stored(0, [2001])))
    assert evaluate.main(["table", str(bundle), "--write-bundles", "--no-progress"]) == 2
    captured = capsys.readouterr()
    (line,) = captured.err.strip().splitlines()
    assert "EVAL.md compares every bundle" in line and "stored table seed(s) 0" in line
    assert "evaluate other on its report seeds too" in line
    assert not (bundle / "eval.json").exists() and not (tmp_path / "EVAL.md").exists()
