"""A program run in a pseudo-terminal (pty.fork), as a person at a keyboard runs it: read its screen, and end it.

The keyboard teleop is tested this way by its own package and by bring-up's runtime tests.
"""

from __future__ import annotations

import os
import select
import signal
import time


def read_terminal(fd: int, seconds: float) -> bytes:
    """What the program wrote to its terminal during the next `seconds` (less if it closed the terminal)."""
    out, end = b"", time.monotonic() + seconds
    while time.monotonic() < end:
        if select.select([fd], [], [], 0.05)[0]:
            try:
                out += os.read(fd, 4096)
            except OSError:  # the child closed the terminal
                break
    return out


def end_terminal(pid: int, fd: int) -> None:
    """Kill the program if it still runs, reap it and close its terminal (for a test's `finally`)."""
    try:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError):
        pass
    os.close(fd)
