"""Evaluation: the paper's Table I in MuJoCo on the model as written, commands beyond straight, a robustness grid
and the estimator over time.

Protocol (Table I): forward command 1.0 m/s, 10 s episodes on flat ground with friction U(0.4, 1.0) (and the
restitution substitute), the fault injected at t = 2 s while walking (a locked joint holds the angle it had
then); 25 conditions (normal, 12 joints x {zero_torque, locked}); `--episodes` per condition (default 10). The
headline runs the `full` model variant (the model as written: elliptic cones, condim-6 feet, self-collisions);
the `training` variant is kept as a reference column. The bundle runs exactly as on the robot: the shared
observation builder with sensor noise, the 30-step history, the student estimator, the policy and the
diagnosis filter of `policy_bundle` and `impaired_loco.diagnosis` (never the privileged teacher).

Metrics:
* `rmse`: forward-velocity RMSE (trunk frame) against the command over t in [2 s, 10 s]; after a fall the robot
  counts as standing still (0 m/s) for the rest of the window. `mean_velocity` over the same window; falls:
  trunk below 0.15 m or tilt over 60 degrees. Commands beyond straight report the RMSE of each commanded
  component (vx, vy, yaw rate).
* Estimator over time, on the filtered diagnosis the robot publishes: `accuracy` = fraction of control steps
  correct from onset + 0.5 s to the end; `false alarms` = fraction of steps naming a joint while none is
  impaired (every normal episode of every command, and the steps before an onset), after 1 s of start-up;
  detection latency = onset -> first 0.25 s of correct diagnosis (p50/p90; never = inf); recovery = a fault
  that ends at t = 5 s -> first 0.25 s of `normal` (never, when the fault was not diagnosed before it ended).
  Every step after a fall is a wrong diagnosis (in the accuracy and as a false alarm). The headline accuracy
  averages the 20 conditions other than the four locked hip-roll joints, which are reported on their own.
* Robustness grid: one axis at a time (joint damping, payload, foot friction, action latency, kp error) x
  {normal, 4 representative faults} x the grid's seeds (3 reported); a cell passes when every seed has no fall
  and RMSE <= 0.25.
* Turning: forward at 1.5 m/s and turning in place at 3.0 rad/s with all joints working, turning in place under
  the 12 FL and RR faults (the paper's Table II), every fault at 0.4 m/s with 0.3 rad/s; a command beyond the
  bundle's `command_ranges` is clamped as the runtime does, and scored against what was asked for. Terrain: 1.0
  m/s up, down and across a 10 degree slope and on 4 cm uneven ground, normal and under the 12 FL and RR faults.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from impaired_loco import policy_bundle
from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode
from impaired_loco.train import episodes as ep
from impaired_loco.train import seed_sets

COMMAND = np.array([1.0, 0.0, 0.0])
EPISODE_S = 10.0
ONSET_S = 2.0
ACCURACY_FROM_S = 0.5  # after the onset
RECOVERY_END_S = 5.0  # faults of the recovery episodes end here
RECOVERY_EPISODES = 2  # per fault condition
HEADLINE_VARIANT = "full"
REFERENCE_VARIANT = "training"
MODES = {"zero_torque": FaultMode.ZERO_TORQUE, "locked": FaultMode.LOCKED}
COMMANDS: dict[str, tuple[float, float, float]] = {
    "forward 1.0": (1.0, 0.0, 0.0), "forward 0.5": (0.5, 0.0, 0.0), "lateral 0.3": (0.0, 0.3, 0.0),
    "forward 0.5 + yaw 0.5": (0.5, 0.0, 0.5), "backward 0.3": (-0.3, 0.0, 0.0),
}
SLOW_COMMAND = (0.4, 0.0, 0.0)  # every fault at this speed too
SLOW_MIN_SPEED = 0.25  # m/s the robot must keep under every fault at SLOW_COMMAND
# The turning suite: the bundles' top speed, turning in place as the paper's Table II did (3.46 rad/s with all
# joints working, 2.60-3.95 under the FL and RR faults), and every fault walking slowly while turning. Commands
# beyond a bundle's command_ranges are clamped to them, as the runtime does, and scored against the command.
TOP_SPEED_COMMAND = (1.5, 0.0, 0.0)
TURN_IN_PLACE_COMMAND = (0.0, 0.0, 3.0)
SLOW_TURN_COMMAND = (0.4, 0.0, 0.3)
TABLE_II_LEGS = ("FL", "RR")  # the legs whose faults the paper's real-robot table tried
# The terrain suite (1.0 m/s forward, normal and the Table II faults); slope headings from the robot's heading.
TERRAINS: dict[str, dict[str, float]] = {
    "slope 10 up": {"slope_deg": 10.0, "slope_heading_deg": 0.0},
    "slope 10 down": {"slope_deg": 10.0, "slope_heading_deg": 180.0},
    "slope 10 across": {"slope_deg": 10.0, "slope_heading_deg": 90.0},
    "uneven 4 cm": {"roughness": 0.04},
}
# Issue 24's targets for these suites: mean achieved (m/s, rad/s) and no fall.
TURN_IN_PLACE_MIN = {"normal": 2.7, "fault": 2.5}
SLOW_TURN_MIN = (0.25, 0.15)  # vx, yaw under every fault at SLOW_TURN_COMMAND
TERRAIN_MIN_SPEED = 0.8
GRID_AXES: dict[str, list[float]] = {
    "joint_damping": [0.1, 0.5, 1.0, 2.0],  # N m s/rad
    "payload": [-1.0, 0.0, 3.0],  # kg
    "friction": [0.2, 0.5, 1.0],
    "latency_ms": [0.0, 10.0, 20.0],
    "kp_scale": [0.8, 1.2],
}
GRID_UNITS = {"joint_damping": "N m s/rad", "payload": "kg", "friction": "", "latency_ms": "ms", "kp_scale": "x kp"}
GRID_CONDITIONS = ["normal", "FL_calf zero_torque", "RR_thigh zero_torque", "FR_thigh locked", "RL_hip zero_torque"]
GRID_RMSE_LIMIT = 0.25
# The paper's Table I ("Ours" and "Baseline"), Isaac Gym, FL and RR legs only; HR hip, HP thigh, KP calf. Its
# "Total Avg" row as printed is not the mean of the fault rows (ours 0.2014, baseline 0.6867 over the 12 faults);
# EVAL.md quotes the paper's figure.
PAPER_TOTAL_ROW = "Total Avg"
PAPER_TABLE_I: dict[str, dict[str, float]] = {
    "normal": {"ours": 0.1699, "baseline": 0.1469},
    "FL_hip zero_torque": {"ours": 0.1507, "baseline": 0.7089},
    "FL_thigh zero_torque": {"ours": 0.2668, "baseline": 0.9747},
    "FL_calf zero_torque": {"ours": 0.1920, "baseline": 0.9252},
    "RR_hip zero_torque": {"ours": 0.1986, "baseline": 0.8928},
    "RR_thigh zero_torque": {"ours": 0.1959, "baseline": 1.0320},
    "RR_calf zero_torque": {"ours": 0.1492, "baseline": 0.8081},
    "FL_hip locked": {"ours": 0.2003, "baseline": 0.2503},
    "FL_thigh locked": {"ours": 0.2333, "baseline": 0.2456},
    "FL_calf locked": {"ours": 0.2456, "baseline": 0.2831},
    "RR_hip locked": {"ours": 0.2001, "baseline": 0.6966},
    "RR_thigh locked": {"ours": 0.1542, "baseline": 0.7086},
    "RR_calf locked": {"ours": 0.2298, "baseline": 0.7139},
    PAPER_TOTAL_ROW: {"ours": 0.1951, "baseline": 0.5787},
}
PAPER_METHODS = ("ours", "baseline")


def paper_figures() -> dict[str, dict[str, float]]:
    """The paper's summary figures per method, read from PAPER_TABLE_I (EVAL.md's paper column): its normal row,
    its Total Avg row and its largest fault row."""
    faults = [row for name, row in PAPER_TABLE_I.items() if name not in ("normal", PAPER_TOTAL_ROW)]
    return {method: {"normal_rmse": PAPER_TABLE_I["normal"][method],
                     "fault_avg_rmse": PAPER_TABLE_I[PAPER_TOTAL_ROW][method],
                     "fault_max_rmse": max(row[method] for row in faults)} for method in PAPER_METHODS}


def conditions() -> list[tuple[str, int, int]]:
    """(name, mask id, mode) of the 25 Table I conditions: normal, then every joint zero torque, then locked."""
    out = [("normal", 0, int(FaultMode.NORMAL))]
    for mode_name, mode in MODES.items():
        for j, joint in enumerate(spec.JOINT_SHORT_NAMES):
            out.append((f"{joint} {mode_name}", j + 1, int(mode)))
    return out


def condition(name: str) -> tuple[int, int]:
    return next((mask, mode) for n, mask, mode in conditions() if n == name)


def is_locked_hip(name: str) -> bool:
    return name.endswith("_hip locked")


def control_steps(seconds: float) -> int:
    return int(round(seconds / spec.CONTROL_DT))


def velocity_rmse(v: np.ndarray, target: float, axis: int | None = None) -> float | np.ndarray:
    """RMSE of `v` against `target`: over everything, or along `axis` (time, for one figure per episode)."""
    out = np.sqrt(np.mean((v - target) ** 2, axis=axis))
    return float(out) if axis is None else out


def rounded(x: float | None, digits: int = 4) -> float | None:
    return None if x is None or not np.isfinite(x) else round(float(x), digits)


# ---------------------------------------------------------------------------------------------- Table I
def table_episodes(episodes: int) -> tuple[ep.EpisodeSet, ep.EpisodeSet]:
    """Table I's episodes (`episodes` per condition, the fault at ONSET_S) and the recovery episodes (every fault,
    RECOVERY_EPISODES each, ending at RECOVERY_END_S); `evaluate_bundle` runs them in this order."""
    conds = conditions()
    onset, end = control_steps(ONSET_S), control_steps(RECOVERY_END_S)
    table = ep.EpisodeSet.concat([ep.episodes(name, episodes, mask, mode, onset) for name, mask, mode in conds])
    recovery = ep.EpisodeSet.concat([ep.episodes(name, RECOVERY_EPISODES, mask, mode, onset, end)
                                     for name, mask, mode in conds[1:]])
    return table, recovery


def evaluate_bundle(bundle: policy_bundle.PolicyBundle, episodes: int, seed: int, progress: bool = True,
                    variant: str = HEADLINE_VARIANT) -> dict:
    """Table I on one model variant, plus the estimator over time and recovery after faults that end."""
    table, recovery = table_episodes(episodes)
    tr = ep.run_episodes(bundle, ep.EpisodeSet.concat([table, recovery]), variant, seed, EPISODE_S, progress,
                         f"{bundle.name} table ({variant})")
    return {
        "bundle": bundle.name, "commit": bundle.metadata.get("commit"), "variant": variant,
        "episodes_per_condition": episodes, "seed": seed,
        "protocol": {"command_mps": COMMAND[0], "episode_s": EPISODE_S, "onset_s": ONSET_S,
                     "rmse_window_s": [ONSET_S, EPISODE_S], "accuracy_from_s": ONSET_S + ACCURACY_FROM_S,
                     "recovery_end_s": RECOVERY_END_S, "friction_range": list(ep.EVAL_FRICTION)},
        **table_figures(tr, table, recovery),
    }


def table_figures(tr: ep.Traces, table: ep.EpisodeSet, recovery: ep.EpisodeSet) -> dict:
    """Table I's rows and summary, and the estimator's figures, from the traces of `table`'s episodes followed by
    `recovery`'s (`table_episodes`)."""
    conds = conditions()
    onset, end = control_steps(ONSET_S), control_steps(RECOVERY_END_S)
    window = slice(onset, control_steps(EPISODE_S))
    acc_from = onset + control_steps(ACCURACY_FROM_S)
    labels = np.array(table.label)
    rows, latencies, locked_hip_latencies = [], [], []
    for name, mask, mode in conds:
        idx = np.flatnonzero(labels == name)
        vx = tr.velocity[window, idx, 0]
        row = {"condition": name, "joint": name.split()[0] if mask else None,
               "mode": {0: "normal", 1: "zero_torque", 2: "locked"}[mode], "episodes": len(idx),
               "rmse": rounded(velocity_rmse(vx, COMMAND[0])), "mean_velocity": rounded(vx.mean()),
               "falls": int(tr.fallen[idx].sum()), "fall_rate": rounded(tr.fallen[idx].mean()),
               "paper": PAPER_TABLE_I.get(name), "estimator_accuracy": None, "detection_latency_s": None}
        if tr.has_estimator:
            start = acc_from if mask else control_steps(ep.SETTLE_S)
            row["estimator_accuracy"] = rounded(tr.correct()[start:, idx].mean())
            if mask:
                lat = [ep.detection_latency(tr, i, onset) for i in idx]
                (locked_hip_latencies if is_locked_hip(name) else latencies).extend(lat)
                row["detection_latency_s"] = rounded(float(np.median(lat)), 3)
        rows.append(row)
    faults = [r for r in rows if r["mode"] != "normal"]
    summary = {
        "normal_rmse": rows[0]["rmse"],
        "fault_avg_rmse": rounded(np.mean([r["rmse"] for r in faults])),
        "fault_max_rmse": rounded(np.max([r["rmse"] for r in faults])),
        "worst_condition": max(faults, key=lambda r: r["rmse"])["condition"],
        "falls": int(sum(r["falls"] for r in rows)), "episodes": int(sum(r["episodes"] for r in rows)),
        "fall_rate": rounded(np.mean([r["fall_rate"] for r in rows])),
    }
    estimator = None
    if tr.has_estimator:
        rec_labels = np.array(recovery.label)
        rec_idx = np.arange(len(table), len(table) + len(recovery))
        rec = [ep.recovery_time(tr, i, onset, end) for i in rec_idx]
        # A condition's slowest recovery; None (JSON null, EVAL.md "never") when one of its episodes never recovered.
        rec_by_cond = {name: rounded(float(np.max([rec[k] for k in np.flatnonzero(rec_labels == name)])), 3)
                       for name, _, _ in conds[1:]}
        fa, normal_steps = ep.false_alarm_steps(tr.select(np.arange(len(table))))
        estimator = {
            "accuracy": rounded(np.mean([r["estimator_accuracy"] for r in faults
                                         if not is_locked_hip(r["condition"])])),
            "accuracy_normal": rows[0]["estimator_accuracy"],
            "accuracy_locked_hips": {r["condition"]: r["estimator_accuracy"] for r in faults
                                     if is_locked_hip(r["condition"])},
            "detection_latency_p50_s": rounded(ep.percentile(latencies, 50), 3),
            "detection_latency_p90_s": rounded(ep.percentile(latencies, 90), 3),
            "undetected_episodes": int(np.sum(~np.isfinite(latencies))),
            "locked_hips_detection_latency_p50_s": rounded(ep.percentile(locked_hip_latencies, 50), 3),
            "false_alarm_steps": fa, "normal_steps": normal_steps,
            "recovery_p50_s": rounded(ep.percentile(rec, 50), 3), "recovery_p90_s": rounded(ep.percentile(rec, 90), 3),
            "recovery_max_s": rounded(float(np.max(rec)), 3), "recovery_never": int(np.sum(~np.isfinite(rec))),
            "recovery_by_condition_max_s": rec_by_cond,
        }
    mean_trace = {name: tr.velocity[:, np.flatnonzero(labels == name), 0].mean(axis=1).round(4).tolist()
                  for name, _, _ in conds}
    return {**summary, "estimator_accuracy": None if estimator is None else estimator["accuracy"],
            "estimator": estimator, "rows": rows, "velocity_trace": {"dt": tr.dt, "mean_by_condition": mean_trace}}


# ---------------------------------------------------------------------------------------------- commands
def evaluate_commands(bundle: policy_bundle.PolicyBundle, episodes: int, seed: int, progress: bool = True,
                      variant: str = HEADLINE_VARIANT) -> dict:
    """Normal walking at every command of COMMANDS, and every fault at SLOW_COMMAND; RMSE per component."""
    onset = control_steps(ONSET_S)
    sets = [ep.episodes(name, episodes, command=cmd) for name, cmd in COMMANDS.items()]
    sets += [ep.episodes(f"{name} @ {SLOW_COMMAND[0]}", episodes, mask, mode, onset, command=SLOW_COMMAND)
             for name, mask, mode in conditions()[1:]]
    spec_all = ep.EpisodeSet.concat(sets)
    tr = ep.run_episodes(bundle, spec_all, variant, seed, EPISODE_S, progress, f"{bundle.name} commands ({variant})")
    rows = _component_rows(sets, spec_all, tr)
    slow = [r for r in rows if r["condition"].endswith(f"@ {SLOW_COMMAND[0]}")]
    out = {"bundle": bundle.name, "variant": variant, "episodes_per_condition": episodes, "seed": seed,
           "rows": rows, "slow_min_mean_speed": rounded(min(r["mean"][0] for r in slow), 3),
           "slow_slowest": min(slow, key=lambda r: r["mean"][0])["condition"],
           "slow_below_target": [r["condition"] for r in slow if r["mean"][0] < SLOW_MIN_SPEED],
           "falls": int(sum(r["falls"] for r in rows))}
    if tr.has_estimator:
        fa, normal_steps = ep.false_alarm_steps(tr)
        out["false_alarm_steps"], out["normal_steps"] = fa, normal_steps
    return out


def _component_rows(sets: list[ep.EpisodeSet], spec_all: ep.EpisodeSet, tr: ep.Traces,
                    commanded: list[np.ndarray] | None = None) -> list[dict]:
    """One row per set: RMSE and mean of each command component over [ONSET_S, EPISODE_S], falls. `commanded`:
    what each set was asked for, where the env was sent less (clamped to the bundle's ranges)."""
    window = slice(control_steps(ONSET_S), control_steps(EPISODE_S))
    labels = np.array(spec_all.label)
    rows = []
    for k, s in enumerate(sets):
        idx = np.flatnonzero(labels == s.label[0])
        cmd = s.command[0] if commanded is None else commanded[k]
        v = tr.velocity[window][:, idx]
        row = {
            "condition": s.label[0], "command": cmd.tolist(), "episodes": len(idx),
            "rmse_vx": rounded(velocity_rmse(v[..., 0], cmd[0])), "rmse_vy": rounded(velocity_rmse(v[..., 1], cmd[1])),
            "rmse_yaw": rounded(velocity_rmse(v[..., 2], cmd[2])),
            "mean": [rounded(x, 3) for x in v.reshape(-1, 3).mean(axis=0)],
            "falls": int(tr.fallen[idx].sum()),
        }
        if commanded is not None and not np.array_equal(s.command[0], cmd):
            row["sent"] = s.command[0].tolist()
        rows.append(row)
    return rows


def _clamped(bundle: policy_bundle.PolicyBundle, command: tuple[float, float, float]) -> tuple[float, float, float]:
    """The command as the runtime passes it to `bundle`: clamped to its command_ranges."""
    low, high = bundle.command_ranges.T
    return tuple(float(x) for x in np.clip(command, low, high))


def table_ii_conditions() -> list[tuple[str, int, int]]:
    """The 12 faults of the FL and RR legs (the paper's Table II), as `conditions` names them."""
    return [c for c in conditions()[1:] if c[0].split("_")[0] in TABLE_II_LEGS]


def evaluate_turning(bundle: policy_bundle.PolicyBundle, episodes: int, seed: int, progress: bool = True,
                     variant: str = HEADLINE_VARIANT) -> dict:
    """Top speed and turning in place with all joints working, turning in place under the Table II faults, and
    every fault at SLOW_TURN_COMMAND; each component's RMSE and mean against the command asked for."""
    onset = control_steps(ONSET_S)
    asked = [("forward 1.5", 0, 0, TOP_SPEED_COMMAND), ("turn in place 3.0", 0, 0, TURN_IN_PLACE_COMMAND)]
    asked += [(f"{name} turn in place 3.0", mask, mode, TURN_IN_PLACE_COMMAND)
              for name, mask, mode in table_ii_conditions()]
    asked += [(f"{name} @ 0.4 + yaw 0.3", mask, mode, SLOW_TURN_COMMAND) for name, mask, mode in conditions()[1:]]
    sets = [ep.episodes(label, episodes, mask, mode, onset, command=_clamped(bundle, cmd))
            for label, mask, mode, cmd in asked]
    spec_all = ep.EpisodeSet.concat(sets)
    tr = ep.run_episodes(bundle, spec_all, variant, seed, EPISODE_S, progress, f"{bundle.name} turning ({variant})")
    rows = _component_rows(sets, spec_all, tr, [np.asarray(a[3], dtype=np.float64) for a in asked])
    in_place = [r for r in rows if r["condition"].endswith("turn in place 3.0")]
    normal_turn, fault_turns = in_place[0], in_place[1:]
    slow = [r for r in rows if r["condition"].endswith("@ 0.4 + yaw 0.3")]
    worst_turn = min(fault_turns, key=lambda r: r["mean"][2])
    return {
        "bundle": bundle.name, "variant": variant, "episodes_per_condition": episodes, "seed": seed,
        "command_ranges": bundle.command_ranges.tolist(), "rows": rows,
        "turn_in_place_normal_yaw": normal_turn["mean"][2],
        "turn_in_place_fault_min_yaw": worst_turn["mean"][2], "turn_in_place_fault_slowest": worst_turn["condition"],
        "turn_in_place_fault_falls": int(sum(r["falls"] for r in fault_turns)),
        "slow_turn_min_vx": min(r["mean"][0] for r in slow), "slow_turn_min_yaw": min(r["mean"][2] for r in slow),
        "slow_turn_falls": int(sum(r["falls"] for r in slow)),
        "targets_met": {
            "turn_in_place_normal": normal_turn["mean"][2] >= TURN_IN_PLACE_MIN["normal"] and not normal_turn["falls"],
            "turn_in_place_faults": all(r["mean"][2] >= TURN_IN_PLACE_MIN["fault"] and not r["falls"]
                                        for r in fault_turns),
            "slow_turn_faults": all(r["mean"][0] >= SLOW_TURN_MIN[0] and r["mean"][2] >= SLOW_TURN_MIN[1]
                                    and not r["falls"] for r in slow),
        },
        "falls": int(sum(r["falls"] for r in rows)),
    }


def evaluate_terrain(bundle: policy_bundle.PolicyBundle, episodes: int, seed: int, progress: bool = True,
                     variant: str = HEADLINE_VARIANT) -> dict:
    """COMMAND on each of TERRAINS, normal and under the Table II faults (onset at ONSET_S)."""
    onset = control_steps(ONSET_S)
    sets = [ep.episodes(f"{terrain} {name}", episodes, mask, mode, onset, command=tuple(COMMAND), **ground)
            for terrain, ground in TERRAINS.items()
            for name, mask, mode in [("normal", 0, int(FaultMode.NORMAL))] + table_ii_conditions()]
    spec_all = ep.EpisodeSet.concat(sets)
    tr = ep.run_episodes(bundle, spec_all, variant, seed, EPISODE_S, progress, f"{bundle.name} terrain ({variant})",
                         terrain_share=1.0)
    rows = _component_rows(sets, spec_all, tr)
    slowest = min(rows, key=lambda r: r["mean"][0])
    return {
        "bundle": bundle.name, "variant": variant, "episodes_per_condition": episodes, "seed": seed,
        "terrains": TERRAINS, "rows": rows, "min_mean_speed": slowest["mean"][0], "slowest": slowest["condition"],
        "below_target": [r["condition"] for r in rows if r["mean"][0] < TERRAIN_MIN_SPEED],
        "falls": int(sum(r["falls"] for r in rows)),
        "targets_met": {"terrain": all(r["mean"][0] >= TERRAIN_MIN_SPEED and not r["falls"] for r in rows)},
    }


# ---------------------------------------------------------------------------------------------- grid
def _grid_cells() -> list[tuple[str, float, str]]:
    return [(axis, value, cond) for axis, values in GRID_AXES.items() for value in values for cond in GRID_CONDITIONS]


def evaluate_grid(bundle: policy_bundle.PolicyBundle, seeds: tuple[int, ...], progress: bool = True,
                  variant: str = HEADLINE_VARIANT) -> dict:
    """The robustness grid: every cell once per seed of `seeds` (one batch per seed; its own seed set, see
    `seed_sets`)."""
    cells = _grid_cells()
    onset = control_steps(ONSET_S)
    window = slice(onset, control_steps(EPISODE_S))
    per_seed = []
    for grid_seed in seeds:
        sets = []
        for axis, value, cond in cells:
            mask, mode = condition(cond)
            dyn = {"latency_substeps": value / (1000.0 * spec.PHYSICS_DT)} if axis == "latency_ms" else {axis: value}
            sets.append(ep.episodes(f"{axis}={value} {cond}", 1, mask, mode, onset, **dyn))
        tr = ep.run_episodes(bundle, ep.EpisodeSet.concat(sets), variant, grid_seed, EPISODE_S, progress,
                             f"{bundle.name} grid seed {grid_seed} ({variant})")
        vx = tr.velocity[window, :, 0]
        per_seed.append((velocity_rmse(vx, COMMAND[0], axis=0), tr.fallen.copy(), vx.mean(axis=0)))
    rows = []
    for c, (axis, value, cond) in enumerate(cells):
        rmse = [float(s[0][c]) for s in per_seed]
        falls = [bool(s[1][c]) for s in per_seed]
        rows.append({"axis": axis, "value": value, "condition": cond, "rmse": [rounded(x) for x in rmse],
                     "falls": int(sum(falls)), "mean_velocity": rounded(float(np.mean([s[2][c] for s in per_seed])), 3),
                     "passed": (not any(falls)) and max(rmse) <= GRID_RMSE_LIMIT})
    damping_1 = next((r for r in rows if r["axis"] == "joint_damping" and r["value"] == 1.0
                      and r["condition"] == "normal"), None)
    worst = sorted(rows, key=lambda r: (r["passed"], -max(r["rmse"])))[:5]
    return {"bundle": bundle.name, "variant": variant, "seeds": list(seeds),
            "rmse_limit": GRID_RMSE_LIMIT, "cells": len(rows), "passed": int(sum(r["passed"] for r in rows)),
            "mean_speed_at_damping_1": None if damping_1 is None else damping_1["mean_velocity"],
            "worst": [f"{r['axis']}={r['value']} {r['condition']}" for r in worst], "rows": rows}


# ---------------------------------------------------------------------------------------------- reports
def plot_traces(results: list[dict], out_dir: Path) -> list[Path]:
    """Velocity over time around the onset, like the paper's Fig. 4, one figure per leg (zero torque + locked)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for leg in spec.LEGS:
        fig, axes = plt.subplots(2, 4, figsize=(16, 6), sharex=True, sharey=True)
        for row, mode in enumerate(MODES):
            names = ["normal"] + [f"{leg}_{jt} {mode}" for jt in spec.JOINT_TYPES]
            for col, name in enumerate(names):
                ax = axes[row, col]
                for res in results:
                    trace = res["velocity_trace"]["mean_by_condition"][name]
                    t = np.arange(len(trace)) * res["velocity_trace"]["dt"]
                    ax.plot(t, trace, label=res["bundle"])
                ax.axhline(COMMAND[0], color="k", ls="--", lw=0.8)
                if name != "normal":
                    ax.axvline(ONSET_S, color="r", ls=":", lw=1.0)
                ax.set_title(name, fontsize=9)
                ax.set_ylim(-0.5, 1.6)
                if col == 0:
                    ax.set_ylabel("forward velocity (m/s)")
                if row == 1:
                    ax.set_xlabel("time (s)")
        axes[0, 0].legend(fontsize=8)
        fig.suptitle(f"{leg} leg: mean forward velocity over episodes, fault at t = {ONSET_S:.0f} s (red)")
        fig.tight_layout()
        path = out_dir / f"eval_velocity_{leg}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def _fmt(x: float | None, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _false_alarm_rate(res: dict) -> float | None:
    est, cmds = res["table"][HEADLINE_VARIANT].get("estimator"), res.get("commands")
    if est is None:
        return None
    fa, steps = est["false_alarm_steps"], est["normal_steps"]
    if cmds and "false_alarm_steps" in cmds:
        fa, steps = fa + cmds["false_alarm_steps"], steps + cmds["normal_steps"]
    return fa / steps if steps else None


def write_markdown(results: list[dict], path: Path, plots: list[Path]) -> None:
    """EVAL.md from the results of `evaluate_all` (one dict per bundle)."""
    names = [r["bundle"] for r in results]
    head = "| metric | " + " | ".join(names) + " | paper (ours / baseline) |"
    sep = "|---|" + "---|" * len(names) + "---|"
    lines = ["# Evaluation: the paper's Table I in MuJoCo on the model as written, and beyond", "",
             "Generated by `make eval` (`python -m impaired_loco.train.evaluate all --write-bundles`, on each "
             "bundle's report seeds); do not edit by hand.", "",
             __doc__.split("\n\n", 1)[1].strip(), "", f"## Summary (`{HEADLINE_VARIANT}` model; `{REFERENCE_VARIANT}` "
             "variant for reference)", "", head, sep]

    def table(res: dict, variant: str) -> dict | None:
        return res.get("table", {}).get(variant)

    figures = paper_figures()
    for key in ("normal_rmse", "fault_avg_rmse", "fault_max_rmse"):
        paper = f"{figures['ours'][key]:.4f} / {figures['baseline'][key]:.4f}" + (" (FL, RR)" if key != "normal_rmse" else "")
        for variant in (HEADLINE_VARIANT, REFERENCE_VARIANT):
            cells = [_fmt((table(r, variant) or {}).get(key), 4) for r in results]
            lines.append(f"| {key} ({variant}) | " + " | ".join(cells) + f" | {paper if variant == HEADLINE_VARIANT else ''} |")
    for variant in (HEADLINE_VARIANT, REFERENCE_VARIANT):
        cells = [f"{t['falls']} of {t['episodes']}" if (t := table(r, variant)) else "-" for r in results]
        lines.append(f"| falls ({variant}) | " + " | ".join(cells) + " | - |")
    lines.append("| worst condition (full) | " + " | ".join(
        (t or {}).get("worst_condition", "-") for t in (table(r, HEADLINE_VARIANT) for r in results)) + " | |")
    lines += ["", "## Estimator over time (`full` model, filtered diagnosis as published on /joint_status)", "",
              "| metric | " + " | ".join(names) + " | target |", "|---|" + "---|" * len(names) + "---|"]

    def est(r: dict, key: str, digits: int = 3, pct: bool = False) -> str:
        e = (table(r, HEADLINE_VARIANT) or {}).get("estimator")
        if not e or e.get(key) is None:
            return "n/a" if not e else "never"
        return f"{100 * e[key]:.1f} %" if pct else f"{e[key]:.{digits}f}"

    fa_cells = [("n/a" if (x := _false_alarm_rate(r)) is None else f"{100 * x:.2f} %") for r in results]
    lines += [
        "| accuracy, 20 conditions without the locked hip-roll joints | " + " | ".join(est(r, "accuracy", pct=True) for r in results) + " | >= 95 % |",
        "| accuracy in normal walking | " + " | ".join(est(r, "accuracy_normal", pct=True) for r in results) + " | |",
        "| false alarms (steps naming a joint, none impaired, every command) | " + " | ".join(fa_cells) + " | <= 1 % |",
        "| detection latency p50 / p90 (s) | " + " | ".join(f"{est(r, 'detection_latency_p50_s')} / {est(r, 'detection_latency_p90_s')}" for r in results) + " | p90 <= 0.5 |",
        "| episodes never diagnosed (20 conditions) | " + " | ".join(est(r, "undetected_episodes", 0) for r in results) + " | |",
        "| back to normal after a fault ends, p50 / p90 / max (s) | " + " | ".join(f"{est(r, 'recovery_p50_s')} / {est(r, 'recovery_p90_s')} / {est(r, 'recovery_max_s')}" for r in results) + " | max <= 1 |",
    ]
    for hip in [c for c, _, _ in conditions() if is_locked_hip(c)]:
        cells = []
        for r in results:
            e = (table(r, HEADLINE_VARIANT) or {}).get("estimator")
            cells.append("n/a" if not e else f"{100 * e['accuracy_locked_hips'][hip]:.0f} %")
        lines.append(f"| accuracy, {hip} (reported apart) | " + " | ".join(cells) + " | |")
    lines += ["", "## Per condition, `full` model (RMSE m/s / mean velocity m/s / falls / estimator accuracy) "
              "and `training` RMSE", "",
              "| condition | " + " | ".join(f"{n} | {n} (training)" for n in names) + " | paper ours | paper baseline |",
              "|---|" + "---|---|" * len(names) + "---|---|"]
    ref = results[0]["table"][HEADLINE_VARIANT]
    for i, row in enumerate(ref["rows"]):
        cells = []
        for r in results:
            x = r["table"][HEADLINE_VARIANT]["rows"][i]
            t = table(r, REFERENCE_VARIANT)
            acc = "-" if x["estimator_accuracy"] is None else f"{x['estimator_accuracy']:.2f}"
            cells.append(f"{x['rmse']:.3f} / {x['mean_velocity']:.2f} / {x['falls']} / {acc}")
            cells.append("-" if t is None else f"{t['rows'][i]['rmse']:.3f}")
        paper_row = PAPER_TABLE_I.get(row["condition"], {})
        paper = [f"{paper_row[m]:.4f}" if m in paper_row else "" for m in PAPER_METHODS]
        lines.append(f"| {row['condition']} | " + " | ".join(cells) + f" | {' | '.join(paper)} |")
    if all("commands" in r for r in results):
        lines += ["", f"## Commands beyond straight (`{HEADLINE_VARIANT}` model; RMSE vx / vy / yaw rate, mean "
                  "vx / vy / yaw, falls)", "",
                  "| condition | command | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
        for i, row in enumerate(results[0]["commands"]["rows"]):
            cells = []
            for r in results:
                x = r["commands"]["rows"][i]
                mean = " / ".join(f"{m:.2f}" for m in x["mean"])
                cells.append(f"{x['rmse_vx']:.3f} / {x['rmse_vy']:.3f} / {x['rmse_yaw']:.3f}; {mean}; {x['falls']}")
            lines.append(f"| {row['condition']} | {row['command']} | " + " | ".join(cells) + " |")
        lines += ["", "| at 0.4 m/s under every fault | " + " | ".join(names) + " |", "|---|" + "---|" * len(names),
                  "| slowest mean forward speed (target >= 0.25 m/s) | " + " | ".join(
                      f"{r['commands']['slow_min_mean_speed']:.2f} ({r['commands']['slow_slowest']})" for r in results) + " |",
                  "| conditions below 0.25 m/s | " + " | ".join(
                      str(len(r["commands"]["slow_below_target"])) for r in results) + " |"]
    lines += _turning_and_terrain_markdown(results, names)
    if all("grid" in r for r in results):
        grid_seeds = "; ".join(f"{r['bundle']} {', '.join(map(str, r['grid']['seeds']))}" for r in results)
        lines += ["", f"## Robustness grid (`{HEADLINE_VARIANT}` model, seeds {grid_seeds}, pass = no fall and RMSE <= "
                  f"{GRID_RMSE_LIMIT} in every seed; target >= 90 % of cells)", "",
                  "| | " + " | ".join(names) + " |", "|---|" + "---|" * len(names),
                  "| cells passed | " + " | ".join(f"{r['grid']['passed']} of {r['grid']['cells']} "
                                                  f"({100 * r['grid']['passed'] / r['grid']['cells']:.0f} %)" for r in results) + " |",
                  "| mean speed at joint damping 1.0, 1.0 m/s command (target >= 0.9) | " + " | ".join(
                      _fmt(r["grid"]["mean_speed_at_damping_1"], 2) for r in results) + " |",
                  "| worst cells | " + " | ".join("; ".join(r["grid"]["worst"]) for r in results) + " |", "",
                  "Worst RMSE over the seeds per cell (falls in brackets):", "",
                  "| axis | value | " + " | ".join(f"{c} ({n})" for n in names for c in GRID_CONDITIONS) + " |",
                  "|---|---|" + "---|" * (len(names) * len(GRID_CONDITIONS))]
        for axis, values in GRID_AXES.items():
            for value in values:
                cells = []
                for r in results:
                    for cond in GRID_CONDITIONS:
                        x = next(c for c in r["grid"]["rows"] if c["axis"] == axis and c["value"] == value
                                 and c["condition"] == cond)
                        mark = "" if x["passed"] else " **x**"
                        cells.append(f"{max(x['rmse']):.2f} ({x['falls']}){mark}")
                lines.append(f"| {axis} ({GRID_UNITS[axis]}) | {value:g} | " + " | ".join(cells) + " |")
    lines += ["", "## Velocity around the fault onset (`full` model)", ""]
    lines += [f"![{p.stem}]({p.name})" for p in plots]
    lines += ["", "Bundles: " + ", ".join(f"`{r['bundle']}` (commit {r['table'][HEADLINE_VARIANT]['commit']}, "
                                          f"{r['table'][HEADLINE_VARIANT]['episodes_per_condition']} episodes per "
                                          f"condition, seed {r['table'][HEADLINE_VARIANT]['seed']})" for r in results), ""]
    path.write_text("\n".join(lines))


def _turning_and_terrain_markdown(results: list[dict], names: list[str]) -> list[str]:
    """EVAL.md's sections of the turning and terrain suites (where every bundle has them)."""
    lines = []
    for suite, title in (("turning", "Top speed and turning (RMSE vx / vy / yaw rate against the command asked "
                                     "for, mean vx / vy / yaw, falls)"),
                         ("terrain", "Terrain, 1.0 m/s (RMSE vx / vy / yaw rate, mean vx / vy / yaw, falls)")):
        if not all(suite in r for r in results):
            continue
        lines += ["", f"## {title}, `{HEADLINE_VARIANT}` model", "",
                  "| condition | command | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
        for i, row in enumerate(results[0][suite]["rows"]):
            cells = []
            for r in results:
                x = r[suite]["rows"][i]
                mean = " / ".join(f"{m:.2f}" for m in x["mean"])
                sent = f" (sent {x['sent']})" if "sent" in x else ""
                cells.append(f"{x['rmse_vx']:.3f} / {x['rmse_vy']:.3f} / {x['rmse_yaw']:.3f}; {mean}; {x['falls']}{sent}")
            lines.append(f"| {row['condition']} | {row['command']} | " + " | ".join(cells) + " |")
        lines += ["", "| targets met | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        for key in results[0][suite]["targets_met"]:
            lines.append(f"| {key} | " + " | ".join("yes" if r[suite]["targets_met"][key] else "no" for r in results)
                         + " |")
    return lines


SUITES = ("table", "commands", "grid", "turning", "terrain")


def evaluate_all(bundle: policy_bundle.PolicyBundle, suites: tuple[str, ...], episodes: int, seed: int,
                 previous: dict | None = None, progress: bool = True, grid_seeds: tuple[int, ...] = ()) -> dict:
    """Run `suites` for one bundle (the per-condition suites on `seed`, the grid on `grid_seeds`); suites not run
    keep their `previous` results."""
    if "grid" in suites and not grid_seeds:
        raise ValueError("the grid needs its own seeds (grid_seeds)")
    res = {k: v for k, v in (previous or {}).items() if k in SUITES}
    res["bundle"] = bundle.name
    t0 = time.perf_counter()
    if "table" in suites:
        res["table"] = {v: evaluate_bundle(bundle, episodes, seed, progress, v) for v in (HEADLINE_VARIANT, REFERENCE_VARIANT)}
    if "commands" in suites:
        res["commands"] = evaluate_commands(bundle, episodes, seed, progress)
    if "grid" in suites:
        res["grid"] = evaluate_grid(bundle, grid_seeds, progress)
    if "turning" in suites:
        res["turning"] = evaluate_turning(bundle, episodes, seed, progress)
    if "terrain" in suites:
        res["terrain"] = evaluate_terrain(bundle, episodes, seed, progress)
    res["eval_wall_time_s"] = round(time.perf_counter() - t0, 1)
    return res


def stored_seeds(res: dict, suite: str) -> list[int]:
    """The seeds a result of `evaluate_all` ran `suite` on."""
    if suite == "table":
        return sorted({t["seed"] for t in res["table"].values()})
    return list(res["grid"]["seeds"]) if suite == "grid" else [res[suite]["seed"]]


def without_seen(metadata: dict, res: dict) -> tuple[dict, dict[str, str]]:
    """`res` (stored results) without the suites run on a seed the bundle's selection saw, and the reason for each
    left out (a suite -> line): a stored figure on such a seed is no report either."""
    kept, left_out = dict(res), {}
    for suite in SUITES:
        if suite in res:
            try:
                seed_sets.check_unseen(metadata, stored_seeds(res, suite), f"stored {suite}")
            except seed_sets.SeedError as err:
                del kept[suite]
                left_out[suite] = str(err)
    return kept, left_out


def _stored_others(done: set[str]) -> list[dict]:
    """The stored results of the bundles in policies/ other than `done`, without their suites on seeds their
    selection saw; SeedError when that leaves one without its table (EVAL.md would have no row for it)."""
    out = []
    for path in sorted(policy_bundle.POLICIES_DIR.glob("*/eval.json")):
        other = json.loads(path.read_text())
        if other.get("bundle") in done or "table" not in other:
            continue
        metadata = json.loads((path.parent / policy_bundle.METADATA_FILE).read_text())
        other, left_out = without_seen(metadata, other)
        if "table" not in other:
            raise seed_sets.SeedError(f"EVAL.md compares every bundle in {policy_bundle.POLICIES_DIR}: "
                                      f"{left_out['table']}; evaluate {path.parent.name} on its report seeds too")
        print("\n".join(f"left out: {line}" for line in left_out.values())
              or f"{path.parent.name}: stored results from {path}")
        out.append(other)
    return out


def _seeds(bundle: policy_bundle.PolicyBundle, seed: int | None, grid: list[int] | None) -> tuple[int, tuple[int, ...]]:
    """The evaluation and grid seeds for `bundle`: as given, else its report seeds; SeedError if selection saw one."""
    report = seed_sets.report_seeds(bundle.metadata) or seed_sets.DEFAULT_REPORT
    out = (report.evaluation[0] if seed is None else seed, tuple(report.grid if grid is None else grid))
    seed_sets.check_unseen(bundle.metadata, [out[0]], "evaluation")
    seed_sets.check_unseen(bundle.metadata, out[1], "grid")
    return out


def _summary(res: dict, suites: tuple[str, ...]) -> str:
    t = res["table"][HEADLINE_VARIANT]
    stored = [s for s in SUITES if s in res and s not in suites]
    line = (f"{res['bundle']} ({HEADLINE_VARIANT}, seed {t['seed']}"
            + (", stored" if "table" in stored else "") + f"): normal {t['normal_rmse']:.3f}, fault avg "
            f"{t['fault_avg_rmse']:.3f}, max {t['fault_max_rmse']:.3f} ({t['worst_condition']}), falls "
            f"{t['falls']}/{t['episodes']}, estimator {t['estimator_accuracy']}, false alarms {_false_alarm_rate(res)}")
    if "grid" in res:
        g = res["grid"]
        line += (f", grid {g['passed']}/{g['cells']} (seeds {', '.join(map(str, g['seeds']))}"
                 + (", stored from an earlier run, not run now)" if "grid" in stored else ")"))
    return line


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="impaired_loco.train.evaluate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("suite", nargs="?", default="all", choices=("all",) + SUITES,
                        help="what to run (default all); the others keep their results from each bundle's eval.json")
    parser.add_argument("bundles", nargs="*", help="bundle names or paths (default: every bundle in policies/)")
    parser.add_argument("--episodes", type=int, default=10, help="episodes per condition (table and commands)")
    parser.add_argument("--seed", type=int,
                        help="seed of the table and commands suites (default: the bundle's report_seeds); a seed the "
                             "bundle's selection saw is refused")
    parser.add_argument("--grid-seeds", type=int, nargs="+", metavar="SEED",
                        help="the grid's seeds, one batch each (default: the bundle's report_seeds)")
    parser.add_argument("--write-bundles", action="store_true",
                        help="write each bundle's eval.json, and EVAL.md and the plots into policies/ (the shipped "
                             "record: only on the bundle's report seeds)")
    parser.add_argument("--out", type=Path,
                        help="write each bundle's eval.json as OUT/<bundle>/eval.json, EVAL.md and the plots into OUT")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars (for log files)")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(2)
    suites = SUITES if args.suite == "all" else (args.suite,)
    names = args.bundles or sorted(p.name for p in policy_bundle.POLICIES_DIR.glob("*")
                                   if (p / policy_bundle.METADATA_FILE).is_file())
    if not names:
        parser.error(f"no bundles given and none in {policy_bundle.POLICIES_DIR}")
    # Every bundle loaded and every seed checked before anything runs: a refusal comes before an hour of episodes.
    plan = []
    try:
        for name in names:
            try:
                bundle = policy_bundle.PolicyBundle.load(name, backend="onnxruntime")
            except policy_bundle.BundleError as err:
                parser.error(str(err))
            seed, grid_seeds = _seeds(bundle, args.seed, args.grid_seeds)
            report = seed_sets.report_seeds(bundle.metadata)
            if args.write_bundles and (report is None or (seed,) != report.evaluation
                                       or ("grid" in suites and grid_seeds != report.grid)):
                raise seed_sets.SeedError(f"{bundle.name}: --write-bundles stores the bundle's record, which is on "
                                          f"its report_seeds only ({report.to_dict() if report else 'none recorded'})")
            if "table" not in suites:  # the summary and EVAL.md stand on a Table I: one on unseen seeds must exist
                eval_file = (args.out / bundle.name if args.out else bundle.path) / "eval.json"
                stored = json.loads(eval_file.read_text()) if eval_file.is_file() else {}
                if "table" not in without_seen(bundle.metadata, stored)[0]:
                    parser.error(f"{bundle.name}: no Table I results on unseen seeds in {eval_file.parent} yet; "
                                 f"run the 'table' suite there first (or 'all')")
            plan.append((bundle, seed, grid_seeds))
        out_dir = args.out or (policy_bundle.POLICIES_DIR if args.write_bundles else None)
        # EVAL.md in policies/ compares every shipped bundle: those not evaluated now come in with their eval.json.
        others = (_stored_others({b.name for b, _, _ in plan})
                  if out_dir == policy_bundle.POLICIES_DIR and args.bundles else [])
    except seed_sets.SeedError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    results = []
    for bundle, seed, grid_seeds in tqdm(plan, desc="bundles", unit="bundle",
                                         disable=args.no_progress or len(plan) == 1):
        eval_file = (args.out / bundle.name if args.out else bundle.path) / "eval.json"
        previous = None
        if eval_file.is_file():
            previous, left_out = without_seen(bundle.metadata, json.loads(eval_file.read_text()))
            for suite, line in left_out.items():
                if suite not in suites:
                    print(f"left out: {line}")
        res = evaluate_all(bundle, suites, args.episodes, seed, previous, progress=not args.no_progress,
                           grid_seeds=grid_seeds)
        results.append(res)
        if out_dir is not None:
            eval_file.parent.mkdir(parents=True, exist_ok=True)
            eval_file.write_text(json.dumps(res, indent=1) + "\n")
        print(_summary(res, suites))
    if out_dir is None:
        print("wrote nothing (--write-bundles stores the record in policies/, --out DIR writes elsewhere)")
        return 0
    results = sorted(results + others, key=lambda r: r["bundle"])
    out_dir.mkdir(parents=True, exist_ok=True)
    plots = plot_traces([r["table"][HEADLINE_VARIANT] for r in results], out_dir)
    write_markdown(results, out_dir / "EVAL.md", plots)
    print(f"wrote {out_dir / 'EVAL.md'} and {len(plots)} plots")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
