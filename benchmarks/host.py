"""What the machine was doing while a benchmark measured: CPU time of its processes, the busiest other processes.

Benchmarks here run beside whatever else the machine runs (a shared 2-core box had load averages of 10-20), so
each result records its processes' own CPU time and the top of `ps`, to read the numbers against.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path


def cpu_seconds(pid: int) -> float:
    """User + system CPU time (s) of process `pid`, all its threads, so far (/proc/<pid>/stat utime + stime)."""
    # The command name in parentheses may hold spaces: the fields are counted after its closing parenthesis.
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def busiest_processes(count: int = 6, width: int = 140) -> list[str]:
    """The `count` processes using the most CPU (`ps`: %CPU and command line, cut to `width` characters)."""
    out = subprocess.run(["ps", "-eo", "pcpu,args", "--sort=-pcpu"], capture_output=True, text=True).stdout
    return [line.strip()[:width] for line in out.splitlines()[1 : count + 1]]
