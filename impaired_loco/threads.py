"""Per-thread scheduling for the real-time processes (policy node, hardware bridge): Linux applies a policy,
priority or CPU set to one thread at a time, and a process's priority is only as good as its slowest thread
that the control thread waits for (the GIL)."""

from __future__ import annotations

import os
from collections.abc import Callable


def for_each_thread(apply: Callable[[int], None]) -> str | None:
    """`apply(thread id)` for every thread of this process; None on success, else why not."""
    try:
        for task in os.listdir("/proc/self/task"):
            try:
                apply(int(task))
            except ProcessLookupError:
                pass  # a thread that ended meanwhile
    except (OSError, AttributeError) as err:
        return str(err)
    return None
