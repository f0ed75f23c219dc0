"""A bundle's stored evaluation against issue 24's targets, target by target, met or not (not a test).

    python benchmarks/issue24_targets.py [BUNDLE] [--out benchmarks/issue24_targets.md]

Reads what the evaluation wrote, nothing is rerun here: the bundle's `eval.json` (`make eval-record`, or
`python -m impaired_loco.train.evaluate all --write-bundles`: every suite on the bundle's report seeds) and
`fall_screen.json` (`python -m impaired_loco.train.fall_screen BUNDLE --write-bundles`), and
`benchmarks/training.json` (`benchmarks/train_bench.py`) for the training targets. A suite that is missing, or
that ran on a seed the bundle's selection saw, is reported as such instead of a figure.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from impaired_loco import policy_bundle
from impaired_loco.train import evaluate as ev
from impaired_loco.train import fall_screen, seed_sets

ROOT = Path(__file__).resolve().parents[1]
Row = tuple[str, str, str, bool | None]  # label, target, what was measured, met (None: reported, no target)


def _fmt(x: float | None, digits: int = 3) -> str:
    return "never" if x is None else f"{x:.{digits}f}"


def _where_fell(rows: list[dict]) -> str:
    fell = [f"{r['condition']} {r['falls']}" for r in rows if r["falls"]]
    return f" ({', '.join(fell)})" if fell else ""


def _row(rows: list[dict], condition: str) -> dict:
    return next(r for r in rows if r["condition"] == condition)


def table_rows(res: dict) -> list[Row]:
    t = res["table"][ev.HEADLINE_VARIANT]
    est = t["estimator"]
    by_condition = est["recovery_by_condition_max_s"]
    twenty = [v for k, v in by_condition.items() if not ev.is_locked_hip(k)]
    back20 = None if any(v is None for v in twenty) else max(twenty)
    fa = est["false_alarm_steps"] / max(est["normal_steps"], 1)
    return [
        ("normal RMSE", "<= 0.06", _fmt(t["normal_rmse"]), t["normal_rmse"] <= 0.06),
        ("fault average RMSE", "<= 0.09", _fmt(t["fault_avg_rmse"]), t["fault_avg_rmse"] <= 0.09),
        ("worst condition RMSE", "<= 0.20", f"{_fmt(t['fault_max_rmse'])} ({t['worst_condition']})",
         t["fault_max_rmse"] <= 0.20),
        ("falls in Table I", "0 of 250", f"{t['falls']} of {t['episodes']}", t["falls"] == 0),
        ("estimator accuracy, 20 non-hip-roll faults", ">= 99 %", f"{100 * est['accuracy']:.2f} %",
         est["accuracy"] >= 0.99),
        ("false alarms (Table I normal steps)", "<= 0.1 %", f"{100 * fa:.3f} % ({est['false_alarm_steps']} of "
         f"{est['normal_steps']})", fa <= 0.001),
        ("detection latency p90", "<= 0.4 s", f"{_fmt(est['detection_latency_p90_s'], 2)} s",
         est["detection_latency_p90_s"] is not None and est["detection_latency_p90_s"] <= 0.4),
        ("back to normal after a fault ends, max over the 20", "<= 1 s", f"{_fmt(back20, 2)} s",
         back20 is not None and back20 <= 1.0),
        ("... over all 24 (the locked hip-roll joints included)", "(reported)",
         f"{est['recovery_never']} episodes never back, as never diagnosed ("
         + ", ".join(k for k, v in by_condition.items() if v is None) + ")" if est["recovery_never"]
         else f"{_fmt(est['recovery_max_s'], 2)} s", None),
    ]


def commands_rows(res: dict) -> list[Row]:
    rows = res["commands"]["rows"]
    lat, yaw, back = _row(rows, "lateral 0.3"), _row(rows, "forward 0.5 + yaw 0.5"), _row(rows, "backward 0.3")
    return [
        ("lateral 0.3 m/s: mean vy", ">= 0.27", _fmt(lat["mean"][1]), lat["mean"][1] >= 0.27),
        ("lateral 0.3 m/s: vy RMSE", "<= 0.06", _fmt(lat["rmse_vy"]), lat["rmse_vy"] <= 0.06),
        ("yaw 0.5 rad/s with 0.5 m/s: mean yaw rate", ">= 0.45", _fmt(yaw["mean"][2]), yaw["mean"][2] >= 0.45),
        ("yaw 0.5 rad/s with 0.5 m/s: yaw RMSE", "<= 0.10", _fmt(yaw["rmse_yaw"]), yaw["rmse_yaw"] <= 0.10),
        ("backward -0.3 m/s: mean vx", "within 0.05", _fmt(back["mean"][0]), abs(back["mean"][0] + 0.3) <= 0.05),
        ("falls in the commands suite", "0", str(res["commands"]["falls"]), res["commands"]["falls"] == 0),
    ]


def turning_rows(res: dict) -> list[Row]:
    tu = res["turning"]
    slow = [r for r in tu["rows"] if r["condition"].endswith("@ 0.4 + yaw 0.3")]
    slow_yaw = [r["condition"].split(" @")[0] for r in slow if r["mean"][2] < ev.SLOW_TURN_MIN[1]]
    in_place = _row(tu["rows"], "turn in place 3.0")
    return [
        ("24 faults at 0.4 m/s + 0.3 rad/s: falls", "0", f"{tu['slow_turn_falls']} in {sum(r['episodes'] for r in slow)}"
         + _where_fell(slow), tu["slow_turn_falls"] == 0),
        ("... slowest vx", ">= 0.25", _fmt(tu["slow_turn_min_vx"]), tu["slow_turn_min_vx"] >= ev.SLOW_TURN_MIN[0]),
        ("... slowest yaw rate", ">= 0.15", f"{_fmt(tu['slow_turn_min_yaw'])}; {len(slow_yaw)} of 24 below"
         + (f" ({', '.join(slow_yaw)})" if slow_yaw else ""), not slow_yaw),
        ("turn in place 3.0 rad/s, all joints working", ">= 2.7",
         f"{_fmt(tu['turn_in_place_normal_yaw'])} (sent {in_place.get('sent', in_place['command'])[2]:g}, "
         f"ranges yaw {tu['command_ranges'][2]})", tu["targets_met"]["turn_in_place_normal"]),
        ("turn in place 3.0 rad/s, 12 FL/RR faults", ">= 2.5, no fall",
         f"slowest {_fmt(tu['turn_in_place_fault_min_yaw'])} ({tu['turn_in_place_fault_slowest']}), "
         f"{tu['turn_in_place_fault_falls']} falls", tu["targets_met"]["turn_in_place_faults"]),
    ]


def terrain_rows(res: dict) -> list[Row]:
    te = res["terrain"]
    return [("terrain, 1.0 m/s, normal and 12 FL/RR faults", ">= 0.8 m/s, no fall",
             f"{len(te['below_target'])} of {len(te['rows'])} rows below 0.8 (slowest {_fmt(te['min_mean_speed'])}, "
             f"{te['slowest']}), {te['falls']} falls in {sum(r['episodes'] for r in te['rows'])}{_where_fell(te['rows'])}",
             te["targets_met"]["terrain"])]


def grid_and_screen_rows(res: dict, screen: dict | None, metadata: dict) -> list[Row]:
    g = res["grid"]
    out = [("robustness grid", ">= 70 of 75", f"{g['passed']} of {g['cells']} (seeds {g['seeds']})",
            g["passed"] >= 70)]
    if screen is None:
        return out + [("fall screen", "<= 1 in 3,072", "no fall_screen.json", False)]
    try:
        seed_sets.check_unseen(metadata, screen["seeds"], "stored fall screen")
    except seed_sets.SeedError as err:
        return out + [("fall screen", "<= 1 in 3,072", str(err), False)]
    return out + [("fall screen", "<= 1 in 3,072", f"{screen['falls']} in {screen['episodes']} (seeds "
                   f"{screen['seeds']})", screen["falls"] <= 1 and screen["episodes"] >= 3072)]


def training_rows(bench: dict) -> list[Row]:
    estimate = bench["from_scratch_estimate_h"]
    return [
        ("throughput, fraction of the rollout's physics ceiling", ">= 0.80",
         f"{bench['fraction_of_ceiling']:.3f} ({bench['end_to_end_env_steps_per_s']} of "
         f"{bench['physics_ceiling_env_steps_per_s']} env steps/s)", bench["fraction_of_ceiling"] >= 0.8),
        ("recipe wall time (estimated at that rate)", "<= 8 h",
         ", ".join(f"{k} {v} h" for k, v in estimate.items() if k != "recipe"),
         estimate["training stages"] <= 8.0),
    ]


def report(bundle_dir: Path) -> str:
    """The markdown report."""
    metadata = json.loads((bundle_dir / "metadata.json").read_text())
    res, left_out = ev.without_seen(metadata, json.loads((bundle_dir / "eval.json").read_text()))
    screen_path = bundle_dir / fall_screen.SCREEN_FILE
    screen = json.loads(screen_path.read_text()) if screen_path.is_file() else None
    bench = json.loads((ROOT / "benchmarks" / "training.json").read_text())
    sections = [("Table I and the estimator", "table", lambda: table_rows(res)),
                ("Commands", "commands", lambda: commands_rows(res)),
                ("Turning", "turning", lambda: turning_rows(res)),
                ("Terrain", "terrain", lambda: terrain_rows(res)),
                ("Grid and fall screen", "grid", lambda: grid_and_screen_rows(res, screen, metadata)),
                ("Training", None, lambda: training_rows(bench))]
    episodes = res["table"][ev.HEADLINE_VARIANT]["episodes_per_condition"] if "table" in res else "?"
    seeds = {suite: ev.stored_seeds(res, suite) for suite in ev.SUITES if suite in res}
    lines = [f"# {bundle_dir.name} against issue 24's targets", "",
             f"Generated by `python benchmarks/issue24_targets.py {bundle_dir.name}` from the bundle's stored "
             "`eval.json`, `fall_screen.json` and `benchmarks/training.json`; do not edit by hand.", "",
             f"Report seeds: {metadata.get('report_seeds')}; seeds selection saw: "
             f"{ {k: v for k, v in metadata.get('selection_seeds', {}).items() if k != 'note'} }; stored suites' "
             f"seeds: {seeds}. `full` model, {episodes} episodes per condition.", "", "| target | asked | measured | met |", "|---|---|---|---|"]
    met = checked = 0
    for title, suite, rows_of in sections:
        if suite is not None and suite not in res:
            lines.append(f"| **{title}** | | {left_out.get(suite, 'not in eval.json')} | no |")
            checked += 1
            continue
        lines.append(f"| **{title}** | | | |")
        for label, target, measured, ok in rows_of():
            lines.append(f"| {label} | {target} | {measured} | {'-' if ok is None else 'yes' if ok else 'no'} |")
            if ok is not None:
                checked += 1
                met += bool(ok)
    lines += ["", f"{met} of {checked} targets met.", ""]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bundle", nargs="?", default="go1_fault_aware", help="bundle name (in policies/) or path")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "issue24_targets.md")
    args = parser.parse_args()
    path = Path(args.bundle)
    bundle_dir = path if path.is_dir() else policy_bundle.POLICIES_DIR / args.bundle
    text = report(bundle_dir)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
