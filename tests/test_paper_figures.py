"""EVAL.md's paper column comes from one table in code (evaluate.PAPER_TABLE_I, the paper's Table I)."""

from impaired_loco.train import evaluate


def test_the_paper_figures_are_read_from_table_i():
    figures = evaluate.paper_figures()
    # As printed in the paper (Table I: Normal row, Total Avg row, the largest fault rows of each column).
    assert figures["ours"] == {"normal_rmse": 0.1699, "fault_avg_rmse": 0.1951, "fault_max_rmse": 0.2668}
    assert figures["baseline"] == {"normal_rmse": 0.1469, "fault_avg_rmse": 0.5787, "fault_max_rmse": 1.0320}
    # Table I's 12 fault rows: FL and RR legs, each joint, zero torque and locked.
    faults = [name for name in evaluate.PAPER_TABLE_I if name != "normal"]
    assert len(faults) == 12 and all(name.split("_")[0] in ("FL", "RR") for name in faults)


def test_every_paper_row_is_a_condition_the_evaluation_runs():
    names = {name for name, _, _ in evaluate.conditions()}
    assert set(evaluate.PAPER_TABLE_I) <= names
