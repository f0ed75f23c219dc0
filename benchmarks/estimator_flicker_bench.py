"""Which difference between the evaluation and the ROS stack makes the status head flicker.

Not a test. Through the ROS stack the raw per-step argmax of the status head names a joint in about a fifth of
the steps of normal walking (benchmarks/estimator_ros.json); in the evaluation harness, on the same bundle and
model, far fewer. The message path is not the cause (test_observation_parity.py: the same o_t to 1e-6). What is
left differs in the closed loop: the harness adds the observation noise and the 0-20 ms action latency of
training, the stack has no noise and a short, fixed latency (its node samples each state 0-4 ms after a physics
step; the command acts from the next one). This walks the bundle directly in the harness
(`impaired_loco.train.episodes`, the `full` model, no fault) with the noise on and off, the latency drawn as in
training or pinned to 0-20 ms, and the observed state the policy step's last or one 0-4 ms older, and reports the share of steps whose raw argmax names a joint
and the share whose filtered diagnosis (what /joint_status publishes) does.

    python benchmarks/estimator_flicker_bench.py [--policy PATH] [--episodes 8] [--seconds 20]
Writes benchmarks/estimator_flicker.json and prints the table. Run inside scripts/env.sh.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

import numpy as np

from impaired_loco import policy_bundle
from impaired_loco.train import episodes as ep

OUT = Path(__file__).resolve().parent / "estimator_flicker.json"
SETTLE_S = 2.0  # as estimator_ros_bench: the gait settles and the 30-step history fills
COMMANDS = {"forward 1.0": (1.0, 0.0, 0.0), "lateral 0.3": (0.0, 0.3, 0.0)}
NO_NOISE = dict(noise_joint_pos=0.0, noise_joint_vel=0.0, noise_gyro=0.0, noise_quat=0.0)
SUBSTEP_MS = 4
# (EnvConfig overrides, pinned action latency in physics substeps or None for training's U{0..5}).
SETUPS: dict[str, tuple[dict[str, float], int | None]] = {
    "as make eval (noise, 0-20 ms latency)": ({}, None),
    "no observation noise": (NO_NOISE, None),
    **{f"noise, latency {k * SUBSTEP_MS} ms": ({}, k) for k in (0, 1, 5)},
    **{f"no noise, latency {k * SUBSTEP_MS} ms": (NO_NOISE, k) for k in (0, 1, 2, 5)},
    **{f"no noise, latency {k * SUBSTEP_MS} ms, state 0-4 ms old": ({**NO_NOISE, "max_state_age_substeps": 1}, k)
       for k in (0, 1)},
}


def measure(bundle: policy_bundle.PolicyBundle, overrides: dict[str, float], latency: int | None,
            command: tuple[float, float, float], count: int, seconds: float, seed: int) -> dict:
    pinned = {} if latency is None else {"latency_substeps": latency}
    tr = ep.run_episodes(bundle, ep.episodes("normal", count, command=command, **pinned), "full", seed, seconds,
                         progress=False, **overrides)
    keep = slice(int(round(SETTLE_S / tr.dt)), None)
    walking = ~tr.fallen
    raw, reported = tr.raw[keep][:, walking], tr.reported[keep][:, walking]
    named = np.bincount(raw[raw != 0], minlength=13)
    return {"steps": int(raw.size), "falls": int(tr.fallen.sum()),
            "raw_argmax_false_alarm_rate": round(float(np.mean(raw != 0)), 4),
            "published_false_alarm_rate": round(float(np.mean(reported != 0)), 4),
            "most_named": [int(k) for k in np.argsort(named)[::-1][:3] if named[k]]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", type=Path, default=policy_bundle.POLICIES_DIR / "go1_fault_aware")
    parser.add_argument("--episodes", type=int, default=8, help="per setup and command")
    parser.add_argument("--seconds", type=float, default=20.0, help="per episode")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    bundle = policy_bundle.PolicyBundle.load(args.policy)
    rows = {}
    for setup, (overrides, latency) in SETUPS.items():
        for name, command in COMMANDS.items():
            rows[f"{setup} | {name}"] = row = measure(bundle, overrides, latency, command, args.episodes,
                                                      args.seconds, args.seed)
            print(f"{setup:40s} {name:12s} raw {100 * row['raw_argmax_false_alarm_rate']:5.1f} %  published "
                  f"{100 * row['published_false_alarm_rate']:4.1f} %  falls {row['falls']}  named "
                  f"{row['most_named']}", flush=True)
    args.out.write_text(json.dumps({
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
        "policy": str(args.policy), "model_variant": "full", "episodes": args.episodes, "seconds": args.seconds,
        "settle_s": SETTLE_S, "seed": args.seed, "rows": rows}, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
