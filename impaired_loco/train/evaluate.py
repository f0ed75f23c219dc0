"""Evaluation reproducing the paper's Table I in MuJoCo, extended to all 12 joints and both fault modes.

Protocol: forward command 1.0 m/s, 10 s episodes on flat ground with randomized friction (and restitution
substitute), the fault injected at t = 2 s while walking (a locked joint holds the angle it had then);
25 conditions (normal, 12 joints x {zero_torque, locked}); `--episodes` per condition (default 5).
The bundle runs exactly as on the robot: the shared observation builder with sensor noise, the 30-step
history, the student estimator and the policy from `policy_bundle` (never the privileged teacher).

Metrics, per condition:
* `rmse`: forward-velocity RMSE (trunk frame x velocity vs the 1.0 m/s command) over t in [2 s, 10 s]
  (from the fault onset on; the first 2 s accelerate from standstill and are left out). After a fall the
  robot counts as standing still (0 m/s) for the rest of the window.
* `mean_velocity` over the same window; `fall_rate`: trunk below 0.15 m or tilt over 60 degrees;
* `estimator_accuracy`: the 13-way joint status (argmax of the estimator's head) equals the truth 1 s after
  the onset (t = 3 s), averaged over episodes; for `normal` the truth is class 0.
Averages: `normal_rmse`, `fault_avg_rmse` and `fault_max_rmse` over the 24 fault conditions, `fall_rate` and
`estimator_accuracy` over all 25.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from impaired_loco import policy_bundle
from impaired_loco import robot_spec as spec
from impaired_loco.faults import FaultMode
from impaired_loco.train.env import Go1MaskingEnv, nominal_env_config

COMMAND = np.array([1.0, 0.0, 0.0])
EPISODE_S = 10.0
ONSET_S = 2.0
DIAGNOSIS_DELAY_S = 1.0
MODES = {"zero_torque": FaultMode.ZERO_TORQUE, "locked": FaultMode.LOCKED}
# The paper's Table I ("Ours" and "Baseline"), Isaac Gym, FL and RR legs only; HR hip, HP thigh, KP calf.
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
}
PAPER_AVERAGES = {"ours": 0.1951, "baseline": 0.5787}


@dataclass(frozen=True)
class Condition:
    name: str
    mask: int  # 0 normal, joint index + 1
    mode: int


def conditions() -> list[Condition]:
    out = [Condition("normal", 0, FaultMode.NORMAL)]
    for mode_name, mode in MODES.items():
        for j, joint in enumerate(spec.JOINT_SHORT_NAMES):
            out.append(Condition(f"{joint} {mode_name}", j + 1, mode))
    return out


def evaluate_bundle(bundle: policy_bundle.PolicyBundle, episodes: int, seed: int, progress: bool = True) -> dict:
    """Run every condition x episodes in one batch; returns the eval.json content (with traces for plots)."""
    conds = conditions()
    n = len(conds) * episodes
    cfg = nominal_env_config(num_envs=n, seed=seed, episode_length_s=EPISODE_S + 1.0, friction_range=(0.4, 1.0))
    env = Go1MaskingEnv(cfg)
    cond_of_env = np.repeat(np.arange(len(conds)), episodes)
    masks = np.array([conds[c].mask for c in cond_of_env])
    modes = np.array([conds[c].mode for c in cond_of_env])
    onset_step = int(round(ONSET_S / env.dt))
    onset = np.where(masks > 0, onset_step, -1)
    env.fixed_scenarios = (masks, modes, onset, np.full(n, -1))
    env.fixed_command = COMMAND
    env.restart()
    steps = int(round(EPISODE_S / env.dt))
    diag_step = onset_step + int(round(DIAGNOSIS_DELAY_S / env.dt))
    velocity = np.zeros((steps, n))
    fallen = np.zeros(n, dtype=bool)
    status = np.zeros((steps, n), dtype=np.int64)
    obs = env.get_observations()
    for t in tqdm(range(steps), disable=not progress, desc=bundle.name, unit="step"):
        out = bundle.act(obs["obs"].numpy(), obs["history"].numpy())
        status[t] = out.status_prob.argmax(axis=1)
        obs, _, done, extras = env.step(torch.as_tensor(out.action, dtype=torch.float32))
        fallen |= extras["fell"]
        # Reset envs restart standing still; a fallen robot's speed counts as 0 for the rest of the window.
        velocity[t] = np.where(fallen, 0.0, env.buf.sensordata[:, env.ids.sensor["trunk_linvel"]][:, 0])
    env.close()
    window = slice(onset_step, steps)
    rows = []
    for c, cond in enumerate(conds):
        idx = np.flatnonzero(cond_of_env == c)
        v = velocity[window, idx]
        rmse = float(np.sqrt(np.mean((v - COMMAND[0]) ** 2)))
        truth = cond.mask
        acc = float(np.mean(status[diag_step, idx] == truth)) if bundle.has_estimator else None
        rows.append({
            "condition": cond.name, "joint": cond.name.split()[0] if cond.mask else None,
            "mode": {0: "normal", 1: "zero_torque", 2: "locked"}[int(cond.mode)], "episodes": len(idx),
            "rmse": round(rmse, 4), "mean_velocity": round(float(v.mean()), 4),
            "fall_rate": round(float(fallen[idx].mean()), 4),
            "estimator_accuracy": None if acc is None else round(acc, 4),
            "paper": PAPER_TABLE_I.get(cond.name),
        })
    faults = [r for r in rows if r["mode"] != "normal"]
    accs = [r["estimator_accuracy"] for r in rows if r["estimator_accuracy"] is not None]
    summary = {
        "normal_rmse": rows[0]["rmse"],
        "fault_avg_rmse": round(float(np.mean([r["rmse"] for r in faults])), 4),
        "fault_max_rmse": round(float(np.max([r["rmse"] for r in faults])), 4),
        "fall_rate": round(float(np.mean([r["fall_rate"] for r in rows])), 4),
        "estimator_accuracy": round(float(np.mean(accs)), 4) if accs else None,
    }
    mean_trace = {conds[c].name: velocity[:, cond_of_env == c].mean(axis=1).round(4).tolist() for c in range(len(conds))}
    return {
        "bundle": bundle.name, "commit": bundle.metadata.get("commit"), "episodes_per_condition": episodes,
        "seed": seed, "protocol": {"command_mps": COMMAND[0], "episode_s": EPISODE_S, "onset_s": ONSET_S,
                                   "rmse_window_s": [ONSET_S, EPISODE_S], "diagnosis_at_s": ONSET_S + DIAGNOSIS_DELAY_S,
                                   "friction_range": list(cfg.friction_range)},
        **summary, "rows": rows, "velocity_trace": {"dt": env.dt, "mean_by_condition": mean_trace},
    }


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


def write_markdown(results: list[dict], path: Path, plots: list[Path]) -> None:
    names = [r["bundle"] for r in results]
    lines = [
        "# Evaluation: the paper's Table I in MuJoCo, all 12 joints x {zero torque, locked}",
        "",
        "Generated by `make eval` (`python -m impaired_loco.train.evaluate`); do not edit by hand.",
        "",
        f"Protocol: {__doc__.split('Metrics')[0].split('Protocol: ')[1].strip()}",
        "",
        "RMSE window: t in [2 s, 10 s]; a fallen robot counts as 0 m/s after its fall. Paper numbers: Isaac Gym, "
        "FL and RR legs only (their Table I, columns 'Ours' and 'Baseline'); blank where the paper has none.",
        "",
        "## Summary",
        "",
        "| metric | " + " | ".join(names) + " | paper (ours / baseline) |",
        "|---|" + "---|" * len(names) + "---|",
    ]
    for key, paper in (("normal_rmse", "0.1699 / 0.1469"), ("fault_avg_rmse", "0.1951 / 0.5787 (FL, RR)"),
                       ("fault_max_rmse", "0.2668 / 1.0320"), ("fall_rate", "-"), ("estimator_accuracy", "-")):
        vals = [("n/a" if r[key] is None else f"{r[key]:.4f}") for r in results]
        lines.append(f"| {key} | " + " | ".join(vals) + f" | {paper} |")
    lines += ["", "## Per condition (RMSE m/s / mean velocity m/s / fall rate / estimator accuracy)", "",
              "| condition | " + " | ".join(names) + " | paper ours | paper baseline |",
              "|---|" + "---|" * len(names) + "---|---|"]
    for i, row in enumerate(results[0]["rows"]):
        cells = []
        for r in results:
            x = r["rows"][i]
            acc = "-" if x["estimator_accuracy"] is None else f"{x['estimator_accuracy']:.2f}"
            cells.append(f"{x['rmse']:.3f} / {x['mean_velocity']:.2f} / {x['fall_rate']:.2f} / {acc}")
        paper = row["paper"] or {}
        lines.append(f"| {row['condition']} | " + " | ".join(cells)
                     + f" | {paper.get('ours', '')} | {paper.get('baseline', '')} |")
    lines += ["", "## Velocity around the fault onset", ""]
    lines += [f"![{p.stem}]({p.name})" for p in plots]
    lines += ["", "Bundles: " + ", ".join(f"`{r['bundle']}` (commit {r['commit']}, {r['episodes_per_condition']} "
                                          f"episodes per condition, seed {r['seed']})" for r in results), ""]
    path.write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="impaired_loco.train.evaluate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("bundles", nargs="*", help="bundle names or paths (default: every bundle in policies/)")
    parser.add_argument("--episodes", type=int, default=5, help="episodes per condition")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=policy_bundle.POLICIES_DIR,
                        help="where EVAL.md and the plots go; each bundle's eval.json goes into its own directory")
    parser.add_argument("--no-write-bundles", action="store_true", help="do not write eval.json into the bundles")
    args = parser.parse_args(argv)
    torch.set_num_threads(2)
    names = args.bundles or sorted(p.name for p in policy_bundle.POLICIES_DIR.glob("*")
                                   if (p / policy_bundle.METADATA_FILE).is_file())
    if not names:
        parser.error(f"no bundles given and none in {policy_bundle.POLICIES_DIR}")
    results = []
    for name in names:
        bundle = policy_bundle.PolicyBundle.load(name)
        t0 = time.perf_counter()
        res = evaluate_bundle(bundle, args.episodes, args.seed)
        res["eval_wall_time_s"] = round(time.perf_counter() - t0, 1)
        results.append(res)
        if not args.no_write_bundles:
            (bundle.path / "eval.json").write_text(json.dumps(res, indent=1) + "\n")
        print(f"{bundle.name}: normal {res['normal_rmse']:.3f}, fault avg {res['fault_avg_rmse']:.3f}, "
              f"max {res['fault_max_rmse']:.3f}, falls {res['fall_rate']:.2f}, estimator {res['estimator_accuracy']}")
    args.out.mkdir(parents=True, exist_ok=True)
    plots = plot_traces(results, args.out)
    write_markdown(results, args.out / "EVAL.md", plots)
    print(f"wrote {args.out / 'EVAL.md'} and {len(plots)} plots")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
