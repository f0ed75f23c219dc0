"""SIGINT and SIGTERM as KeyboardInterrupt, for the scripts that start or drive the stack (the CLI, the demo, the
keyboard teleop, the benchmarks). Here, below every package that has such a script, so none imports upwards for it.
"""

from __future__ import annotations

import signal


def interrupt_on_signals() -> None:
    """Make SIGINT and SIGTERM raise KeyboardInterrupt in the main thread, so that a script that started
    children always reaches the code that stops them: whether it was started from a terminal, in the
    background of a shell (which starts it with SIGINT ignored) or by a supervisor that sends SIGTERM."""
    def interrupt(signum: int, frame) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)

    signal.signal(signal.SIGINT, interrupt)
    signal.signal(signal.SIGTERM, interrupt)
