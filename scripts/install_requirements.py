"""Install requirements.txt into a venv with the lock's pins, finding a torch build where the pinned one is missing.

Run by scripts/setup.sh with the venv's interpreter (standard library only): `python scripts/install_requirements.py`.

The lock pins the CPU build of torch (`torch==X+cpu`). Only some package indexes carry it: a local wheel, a
mirror, or the PyTorch CPU index. pip is tried with, in this order, until one installs everything:
  1. the indexes pip is configured with (pip.conf, PIP_* variables): whatever the machine already knows;
  2. the same plus the PyTorch CPU wheel index (CPU_INDEX_URL), which carries every `+cpu` build;
  3. the same indexes, with the lock's torch pin relaxed to its public version (`torch==X`): the registry's
     default build (on x86_64 Linux, CUDA-enabled wheels that also run on a CPU; a larger download).
A source is only left for the next when pip says the pinned torch is not there (or that index cannot be
reached); any other failure stops at once with pip's message. The last line says which torch was installed.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CPU_INDEX_URL = "https://download.pytorch.org/whl/cpu"
# pip's words when the pinned torch cannot be resolved from the indexes it sees. With the public version in
# requirements.txt and the local build in the lock's constraints, pip (25) reports a missing `+cpu` build as a
# conflict between the two, not as a missing distribution.
_NOT_FOUND = re.compile(
    r"(No matching distribution found for|Could not find a version that satisfies the requirement)\s+torch\b"
    r"|Cannot install .*\btorch==\S+ because these package versions have conflicting dependencies",
)
# pip's words when an index cannot be reached at all (offline, proxy, DNS).
_UNREACHABLE = re.compile(r"(Could not fetch URL|Failed to establish a new connection|NewConnectionError|"
                          r"Temporary failure in name resolution|Network is unreachable)")


@dataclass(frozen=True)
class Source:
    """One way of asking pip for the packages."""

    name: str  # for the user: where the torch build came from
    extra_index_url: str | None = None
    relax_torch: bool = False  # use `torch==<public version>` instead of the lock's local build


SOURCES: tuple[Source, ...] = (
    Source("the configured package indexes"),
    Source(f"the PyTorch CPU wheel index ({CPU_INDEX_URL})", extra_index_url=CPU_INDEX_URL),
    Source("the registry's default torch build (the CPU build was not available)", relax_torch=True),
)


def torch_pin(lock_text: str) -> str | None:
    """The lock's `torch==...` line, e.g. 'torch==2.13.0+cpu'; None when torch is not pinned."""
    match = re.search(r"^torch==(\S+)\s*$", lock_text, flags=re.MULTILINE)
    return f"torch=={match.group(1)}" if match else None


def relaxed_lock(lock_text: str) -> str:
    """The lock with torch's local version label dropped: `torch==2.13.0+cpu` -> `torch==2.13.0`."""
    return re.sub(r"^(torch==[^+\s]+)\+\S+\s*$", r"\1", lock_text, flags=re.MULTILINE)


def torch_missing(pip_output: str) -> bool:
    """True when pip failed because it could not find the pinned torch (or could not reach an index)."""
    return bool(_NOT_FOUND.search(pip_output) or _UNREACHABLE.search(pip_output))


def next_source(tried: int, pip_output: str, lock_text: str) -> int | None:
    """Index into SOURCES to try after SOURCES[tried] failed with `pip_output`; None: stop, the failure is final.

    Moving on only makes sense when the failure was torch not being found; relaxing the pin only when the lock
    pins a local build (`+cpu`) that can be relaxed.
    """
    if not torch_missing(pip_output):
        return None
    following = tried + 1
    if following < len(SOURCES) and SOURCES[following].relax_torch:
        pin = torch_pin(lock_text)
        if pin is None or "+" not in pin:
            return None
    return following if following < len(SOURCES) else None


def pip_command(python: str, source: Source, constraints: Path, requirements: Path) -> list[str]:
    cmd = [python, "-m", "pip", "install", "-q", "-r", str(requirements), "-c", str(constraints)]
    if source.extra_index_url:
        cmd += ["--extra-index-url", source.extra_index_url]
    return cmd


Runner = Callable[[list[str]], tuple[int, str]]


def run_pip(cmd: list[str]) -> tuple[int, str]:
    """Run pip, echoing its output as it comes; return its exit code and output."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.append(line)
        sys.stdout.write(line)
    return proc.wait(), "".join(lines)


def install(python: str, lock: Path, run: Runner = run_pip, log: Callable[[str], None] = print,
            requirements: Path = ROOT / "requirements.txt") -> Source | None:
    """Try SOURCES in order (see the module docstring); the one that worked, or None when none did."""
    lock_text = lock.read_text()
    index: int | None = 0
    with tempfile.TemporaryDirectory() as tmp:
        while index is not None:
            source = SOURCES[index]
            constraints = lock
            if source.relax_torch:
                constraints = Path(tmp) / "requirements.relaxed.lock"
                constraints.write_text(relaxed_lock(lock_text))
            if index > 0:
                log(f"setup: {torch_pin(lock_text)} is not available there; trying {source.name}")
            code, output = run(pip_command(python, source, constraints, requirements))
            if code == 0:
                return source
            index = next_source(index, output, lock_text)
    return None


def main() -> int:
    source = install(sys.executable, ROOT / "requirements.lock")
    if source is None:
        return 1
    version = subprocess.run([sys.executable, "-c", "import torch; print(torch.__version__)"],
                             capture_output=True, text=True).stdout.strip() or "unknown"
    print(f"setup: torch {version} from {source.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
