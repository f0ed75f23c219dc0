"""EVAL.md's paper column comes from one table in code (evaluate.PAPER_TABLE_I, the paper's Table I)."""

import re

from impaired_loco import policy_bundle
from impaired_loco.train import evaluate


def test_the_paper_figures_are_read_from_table_i():
    figures = evaluate.paper_figures()
    # As printed in the paper (Table I: Normal row, Total Avg row, the largest fault rows of each column).
    assert figures["ours"] == {"normal_rmse": 0.1699, "fault_avg_rmse": 0.1951, "fault_max_rmse": 0.2668}
    assert figures["baseline"] == {"normal_rmse": 0.1469, "fault_avg_rmse": 0.5787, "fault_max_rmse": 1.0320}
    # Table I's 12 fault rows: FL and RR legs, each joint, zero torque and locked.
    faults = [name for name in evaluate.PAPER_TABLE_I if name not in ("normal", evaluate.PAPER_TOTAL_ROW)]
    assert len(faults) == 12 and all(name.split("_")[0] in ("FL", "RR") for name in faults)


def test_every_paper_row_is_a_condition_the_evaluation_runs():
    names = {name for name, _, _ in evaluate.conditions()}
    assert set(evaluate.PAPER_TABLE_I) - {evaluate.PAPER_TOTAL_ROW} <= names


def test_the_committed_eval_md_quotes_the_table():
    """Every paper figure in policies/EVAL.md (summary and per-condition rows) is the table's."""
    text = (policy_bundle.POLICIES_DIR / "EVAL.md").read_text()
    figures = evaluate.paper_figures()
    for key in ("normal_rmse", "fault_avg_rmse", "fault_max_rmse"):
        (line,) = [ln for ln in text.splitlines() if ln.startswith(f"| {key} ({evaluate.HEADLINE_VARIANT}) |")]
        ours, baseline = map(float, re.findall(r"(\d+\.\d+) / (\d+\.\d+)", line.split("|")[-2])[0])
        assert (ours, baseline) == (figures["ours"][key], figures["baseline"][key])
    quoted = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells and cells[0] in evaluate.PAPER_TABLE_I and cells[-1] and len(cells) > 3:
            quoted[cells[0]] = {"ours": float(cells[-2]), "baseline": float(cells[-1])}
    assert quoted == {k: v for k, v in evaluate.PAPER_TABLE_I.items() if k != evaluate.PAPER_TOTAL_ROW}
