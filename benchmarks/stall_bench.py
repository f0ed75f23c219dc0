"""How long a Python process on this machine stops running now and then: what the bridges' hold rung must cover.

Not a test: it measures and reports. A thread of this process asks to wake every millisecond (as a policy node
waits for its next state) and records how late each wake-up came; `--burners N` processes spin at normal
priority beside it (a loaded machine, as `make test` with other work). A policy process that stalls this long
sends no /joint_commands for the stall plus its 20 ms period: the bridges hold the last command for
`command_timeout` + `hold_timeout` (impaired_loco.stop_ladder) before they stop the robot, and that must be longer
than the stalls this distribution says a healthy process has.

    python benchmarks/stall_bench.py [--seconds 60] [--burners 2]
Writes benchmarks/stall.json and prints the figures.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "stall.json"
TICK = 0.001  # s asked between wake-ups
THRESHOLDS_MS = (10, 20, 50, 100, 150, 200, 300)


def burn(stop_at: float) -> None:
    x = 0
    while time.monotonic() < stop_at:
        x += 1


def measure(seconds: float) -> np.ndarray:
    """Wake-up lateness (s) of every 1 ms sleep over `seconds`."""
    late = []
    end = time.monotonic() + seconds
    now = time.monotonic()
    while now < end:
        asked = now + TICK
        time.sleep(TICK)
        now = time.monotonic()
        late.append(now - asked)
    return np.array(late)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--burners", type=int, default=2, help="busy processes at normal priority beside the probe")
    args = ap.parse_args()
    stop_at = time.monotonic() + args.seconds + 1.0
    burners = [multiprocessing.Process(target=burn, args=(stop_at,), daemon=True) for _ in range(args.burners)]
    for b in burners:
        b.start()
    load0 = os.getloadavg()[0]
    late = measure(args.seconds)
    for b in burners:
        b.join()
    ms = late * 1e3
    result = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()},
        "seconds": args.seconds, "burners": args.burners, "wakeups": int(ms.size),
        "load_average_1min_start": load0, "load_average_1min_end": os.getloadavg()[0],
        "lateness_ms": {f"p{q}": float(np.percentile(ms, q)) for q in (50, 99, 99.9, 99.99)} | {"max": float(ms.max())},
        "stalls_over_ms": {str(t): int(np.sum(ms > t)) for t in THRESHOLDS_MS},
        "longest_10_ms": sorted((float(v) for v in ms), reverse=True)[:10],
    }
    history = json.loads(OUT.read_text()) if OUT.exists() else []
    history.append(result)
    OUT.write_text(json.dumps(history, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    print(f"appended to {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
