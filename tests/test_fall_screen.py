"""The fall screen (impaired_loco/train/fall_screen.py): every fault at both speeds, each fall named."""

import json

import pytest

from impaired_loco import policy_bundle
from impaired_loco.train import evaluate, fall_screen

pytestmark = pytest.mark.slow


def test_the_screen_runs_every_fault_at_both_speeds_and_names_each_fall(random_bundle, tmp_path):
    bundle = random_bundle
    out = tmp_path / "screen.json"
    assert fall_screen.main([str(bundle), "--episodes", "1", "--seeds", "5", "--out", str(out), "--no-progress"]) == 0
    res = json.loads(out.read_text())
    assert [b["command"][0] for b in res["batches"]] == [1.0, 0.4] and res["seeds"] == [5]
    assert res["episodes"] == 48 and all(len(b["rows"]) == 24 for b in res["batches"])
    rows = [(b["command"][0], r) for b in res["batches"] for r in b["rows"]]
    assert res["falls"] == sum(r["falls"] for _, r in rows)
    assert [(f["command"][0], f["condition"], f["falls"]) for f in res["where"]] == [
        (cmd, r["condition"], r["falls"]) for cmd, r in rows if r["falls"]]
    # An untrained policy does not walk: nowhere near either command.
    assert all(r["mean_velocity"] < 0.5 * cmd for cmd, r in rows)


def test_the_shipped_policy_walks_on_through_the_screen():
    bundle = policy_bundle.PolicyBundle.load("go1_fault_aware", backend="onnxruntime")
    res = fall_screen.screen(bundle, (21,), 2, progress=False, conditions=["RR_hip zero_torque"], episode_s=4.0)
    assert res["falls"] == 0 and res["where"] == []
    for batch in res["batches"]:
        (row,) = batch["rows"]
        assert row["mean_velocity"] > 0.7 * batch["command"][0] and row["over_limit"] == 0.0


def test_a_screen_of_no_episodes_is_refused_with_one_line(capsys):
    with pytest.raises(SystemExit) as err:
        fall_screen.main(["go1_fault_aware", "--episodes", "0"])
    assert err.value.code == 2 and "--episodes must be >= 1" in capsys.readouterr().err


@pytest.mark.parametrize("main, argv", [(fall_screen.main, ["no_such_bundle"]),
                                        (evaluate.main, ["table", "no_such_bundle"])], ids=["fall_screen", "evaluate"])
def test_a_missing_bundle_is_one_error_line_not_a_traceback(main, argv, capsys):
    with pytest.raises(SystemExit) as err:
        main(argv)
    text = capsys.readouterr().err
    assert err.value.code == 2 and "no policy bundle at 'no_such_bundle'" in text and "Traceback" not in text
