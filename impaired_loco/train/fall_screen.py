"""Fall screen: every fault, many episodes, on several seeds, at 1.0 and 0.4 m/s, counting falls.

Table I's 10 episodes per condition on one seed can miss a fall that comes once in a few hundred episodes (a
candidate that fell twice under RR_hip zero torque on seed 0 had none in 16 episodes on seed 21). The screen runs
the evaluation's protocol (`impaired_loco.train.evaluate`: the fault 2 s into a 10 s walk, friction U(0.4, 1.0),
the bundle exactly as on the robot) for the 24 faults at the straight command and at the slow one, one batch per
seed and command, and reports per condition the falls, the forward-velocity RMSE and the share of episodes whose
own RMSE exceeds the grid's 0.25 m/s limit. A recipe's selection screens its candidates on the selection's
screen seeds; the report screens the bundle on its report seeds (`seed_sets`: the default here; a seed the
bundle's selection saw is refused). `--write-bundles` stores the result as the bundle's `fall_screen.json`.

    python -m impaired_loco.train.fall_screen go1_fault_aware [--episodes 16] [--seeds S ...] [--write-bundles]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from impaired_loco import policy_bundle
from impaired_loco.train import episodes as ep
from impaired_loco.train import evaluate as ev
from impaired_loco.train import seed_sets

SCREEN_FILE = "fall_screen.json"
EPISODES = 16  # per condition, seed and command
SCREEN_COMMANDS = (tuple(ev.COMMAND.tolist()), ev.SLOW_COMMAND)


def screen_seed(bundle: policy_bundle.PolicyBundle, seed: int, command: tuple[float, float, float], episodes: int,
                conditions: list[str], variant: str = ev.HEADLINE_VARIANT, progress: bool = True,
                episode_s: float = ev.EPISODE_S) -> dict:
    """One batch: `episodes` of each fault in `conditions` at `command`, on `seed`."""
    onset = ev.control_steps(ev.ONSET_S)
    sets = [ep.episodes(name, episodes, *ev.condition(name), onset, command=command) for name in conditions]
    tr = ep.run_episodes(bundle, ep.EpisodeSet.concat(sets), variant, seed, episode_s, progress,
                         f"{bundle.name} seed {seed} @ {command[0]}")
    vx = tr.velocity[onset:ev.control_steps(episode_s), :, 0]
    rows = []
    for k, name in enumerate(conditions):
        v = vx[:, k * episodes:(k + 1) * episodes]
        per_episode = ev.velocity_rmse(v, command[0], axis=0)
        rows.append({"condition": name, "falls": int(tr.fallen[k * episodes:(k + 1) * episodes].sum()),
                     "rmse": ev.rounded(ev.velocity_rmse(v, command[0])),
                     "mean_velocity": ev.rounded(float(v.mean()), 3),
                     "over_limit": ev.rounded(float((per_episode > ev.GRID_RMSE_LIMIT).mean()), 3)})
    return {"seed": seed, "command": list(command), "episodes": episodes * len(conditions),
            "falls": sum(r["falls"] for r in rows), "rows": rows}


def screen(bundle: policy_bundle.PolicyBundle, seeds: tuple[int, ...], episodes: int = EPISODES,
           variant: str = ev.HEADLINE_VARIANT, progress: bool = True, conditions: list[str] | None = None,
           episode_s: float = ev.EPISODE_S) -> dict:
    """Every seed at every screen command; `conditions` default to the 24 faults of Table I."""
    names = conditions or [name for name, _, _ in ev.conditions()[1:]]
    batches = [screen_seed(bundle, seed, cmd, episodes, names, variant, progress, episode_s)
               for seed in seeds for cmd in SCREEN_COMMANDS]
    falls = [{"seed": b["seed"], "command": b["command"], "condition": r["condition"], "falls": r["falls"]}
             for b in batches for r in b["rows"] if r["falls"]]
    return {"bundle": bundle.name, "commit": bundle.metadata.get("commit"), "variant": variant,
            "episodes_per_condition": episodes, "episode_s": episode_s, "onset_s": ev.ONSET_S,
            "seeds": list(seeds), "episodes": sum(b["episodes"] for b in batches),
            "falls": sum(b["falls"] for b in batches), "where": falls, "batches": batches}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="impaired_loco.train.fall_screen", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("bundle", help="bundle name (in policies/) or path")
    parser.add_argument("--episodes", type=int, default=EPISODES, help="per condition, seed and command")
    parser.add_argument("--seeds", type=int, nargs="+", help="default: the bundle's report_seeds")
    parser.add_argument("--variant", choices=("full", "training"), default=ev.HEADLINE_VARIANT)
    parser.add_argument("--out", type=Path, help="result file")
    parser.add_argument("--write-bundles", action="store_true",
                        help=f"store the result as the bundle's {SCREEN_FILE} (on its report seeds only)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars (for log files)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    import torch

    torch.set_num_threads(2)
    try:
        bundle = policy_bundle.PolicyBundle.load(args.bundle, backend="onnxruntime")
    except policy_bundle.BundleError as err:
        parser.error(str(err))
    report = seed_sets.report_seeds(bundle.metadata)
    seeds = tuple(args.seeds or (report or seed_sets.DEFAULT_REPORT).fall_screen)
    try:
        seed_sets.check_unseen(bundle.metadata, seeds, "fall screen")
        if args.write_bundles and (report is None or seeds != report.fall_screen):
            raise seed_sets.SeedError(f"{bundle.name}: --write-bundles stores the bundle's record, which is on its "
                                      f"report_seeds only ({report.to_dict() if report else 'none recorded'})")
    except seed_sets.SeedError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    res = screen(bundle, seeds, args.episodes, args.variant, progress=not args.no_progress)
    outs = [p for p in (args.out, bundle.path / SCREEN_FILE if args.write_bundles else None) if p]
    for out in outs:
        out.write_text(json.dumps(res, indent=1) + "\n")
    for b in res["batches"]:
        print(f"seed {b['seed']} @ {b['command'][0]} m/s: {b['falls']} falls in {b['episodes']}")
    for f in res["where"]:
        print(f"  fall: seed {f['seed']} @ {f['command'][0]} m/s, {f['condition']}: {f['falls']}")
    print(f"{bundle.name} ({args.variant}): {res['falls']} falls in {res['episodes']} episodes; "
          + (f"wrote {', '.join(map(str, outs))}" if outs else "wrote nothing (--out FILE or --write-bundles)"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
