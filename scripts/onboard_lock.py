#!/usr/bin/env python3
"""Check (or rewrite) requirements-onboard.lock by resolving the onboard set as the onboard image would.

    python scripts/onboard_lock.py            # check: exit 0 ok, 1 a problem, 2 the registry is unreachable
    python scripts/onboard_lock.py --write    # rewrite the lock's [pip] section from a fresh resolve

The onboard image (docker/Dockerfile.onboard) is ros:jazzy: Ubuntu 24.04, CPython 3.12, glibc 2.39, on arm64 (the
robot's computer) and x86_64. Its venv sees apt's Python packages (system site packages), so what pip installs
must agree with apt's versions. Without a Docker engine this is what can be checked here: `pip install --dry-run`
of requirements-onboard.txt for cp312 manylinux aarch64 and x86_64, binary wheels only, constrained by the lock,
whose [apt] section pins the apt packages at their noble versions. The check fails when a platform does not
resolve, when a resolved package is missing from the lock or differs from its pin (the lock is incomplete),
when a pin is not used on any platform (stale), or when an [apt] pin would be replaced by pip.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REQUIREMENTS = ROOT / "requirements-onboard.txt"
LOCK = ROOT / "requirements-onboard.lock"
PYTHON_VERSION = "3.12"  # Ubuntu 24.04's python3
GLIBC_MINOR = 39  # Ubuntu 24.04's glibc 2.39: every manylinux_2_Y with Y <= 39 runs there
ARCHES: dict[str, int] = {"aarch64": 17, "x86_64": 5}  # arch -> oldest manylinux glibc minor of that arch
SECTIONS = ("apt", "pip", "no-deps")
SECTION_RE = re.compile(r"^#\s*\[(?P<name>[a-z-]+)\]")
PIN_RE = re.compile(r"^(?P<name>[A-Za-z0-9][A-Za-z0-9._-]*)==(?P<version>[^\s#;]+)\s*(?:#\s*(?P<comment>.*))?$")
PIP_TIMEOUT = 900  # s for one resolve (metadata of ~30 packages)


class RegistryUnreachable(RuntimeError):
    """The package index cannot be reached: the check cannot run (not a failure of the lock)."""


@dataclass(frozen=True)
class Pin:
    name: str
    version: str
    comment: str = ""


def canonical(name: str) -> str:
    """PEP 503 normalized project name."""
    return re.sub(r"[-_.]+", "-", name).lower()


def parse_lock(path: Path = LOCK) -> dict[str, dict[str, Pin]]:
    """Section -> canonical name -> pin. Sections start at a `# [apt]`, `# [pip]` or `# [no-deps]` line."""
    sections: dict[str, dict[str, Pin]] = {s: {} for s in SECTIONS}
    current: str | None = None
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if match := SECTION_RE.match(line):
            current = match["name"]
            if current not in sections:
                raise ValueError(f"{path}:{number}: unknown section [{current}]; valid: {', '.join(SECTIONS)}")
            continue
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        match = PIN_RE.match(line.strip())
        if match is None or current is None:
            raise ValueError(f"{path}:{number}: expected NAME==VERSION inside a section, got {line!r}")
        sections[current][canonical(match["name"])] = Pin(match["name"], match["version"], match["comment"] or "")
    return sections


def apt_packages(lock: dict[str, dict[str, Pin]]) -> list[str]:
    """The Debian package names of the [apt] pins (their comments start with `apt <deb-package> <deb-version>`)."""
    return [pin.comment.split()[1] for pin in lock["apt"].values()]


def platform_args(arch: str) -> list[str]:
    tags = [f"manylinux_2_{minor}_{arch}" for minor in range(GLIBC_MINOR, ARCHES[arch] - 1, -1)]
    tags += [f"manylinux2014_{arch}"] + ([f"manylinux2010_{arch}", f"manylinux1_{arch}"] if arch == "x86_64" else [])
    return [arg for tag in tags for arg in ("--platform", tag)]


def pip_env() -> dict[str, str]:
    """The environment without this machine's pip configuration (local wheel folders, caps, extra indexes): the
    resolve is against the package index, as in the image. An index URL or certificate set in the environment
    is kept (a CI mirror)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PIP_") or k in ("PIP_INDEX_URL", "PIP_CERT")}
    env["PIP_CONFIG_FILE"] = os.devnull
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


def index_url() -> str:
    if url := os.environ.get("PIP_INDEX_URL"):
        return url
    from pip._internal.models.index import PyPI  # noqa: PLC0415 - pip's own default index, not a copy of it

    return PyPI.simple_url


def registry_problem(timeout: float = 15.0) -> str | None:
    """None when the package index answers; otherwise why not."""
    url = index_url().rstrip("/") + "/pip/"
    try:
        with urllib.request.urlopen(url, timeout=timeout) as response:  # noqa: S310 - the configured index
            response.read(1)
    except (urllib.error.URLError, OSError) as exc:
        return f"package index {url} unreachable ({exc})"
    return None


def dry_run(arch: str, args: list[str]) -> dict[str, Pin]:
    """What `pip install --dry-run` would install for cp312 on `arch`: canonical name -> pin."""
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.json"
        cmd = [sys.executable, "-m", "pip", "install", "--dry-run", "--ignore-installed", "--only-binary=:all:",
               *platform_args(arch), "--python-version", PYTHON_VERSION, "--implementation", "cp",
               "--abi", "cp" + PYTHON_VERSION.replace(".", ""), "--quiet", "--report", str(report), *args]
        result = subprocess.run(cmd, env=pip_env(), capture_output=True, text=True, timeout=PIP_TIMEOUT)
        if result.returncode != 0:
            message = (result.stderr or result.stdout).strip()
            if re.search(r"NewConnectionError|Max retries exceeded|Temporary failure in name resolution", message):
                raise RegistryUnreachable(message.splitlines()[-1])
            raise RuntimeError(f"{arch}: pip cannot resolve the onboard set:\n{message}")
        installs = json.loads(report.read_text())["install"]
    return {canonical(i["metadata"]["name"]): Pin(i["metadata"]["name"], i["metadata"]["version"]) for i in installs}


def constraints_file(pins: dict[str, Pin], tmp: Path) -> Path:
    path = tmp / "constraints.txt"
    path.write_text("".join(f"{p.name}=={p.version}\n" for p in pins.values()))
    return path


def resolve(lock: dict[str, dict[str, Pin]], with_pip_pins: bool = True) -> dict[str, dict[str, Pin]]:
    """arch -> what pip installs there (the [pip] and [no-deps] sets together), constrained by the lock's [apt]
    pins and, if `with_pip_pins`, its [pip] pins."""
    out: dict[str, dict[str, Pin]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        pins = {**lock["apt"], **(lock["pip"] if with_pip_pins else {})}
        constraints = constraints_file(pins, Path(tmp))
        no_deps = [f"{p.name}=={p.version}" for p in lock["no-deps"].values()]
        for arch in ARCHES:
            out[arch] = dry_run(arch, ["-r", str(REQUIREMENTS), "-c", str(constraints)])
            if no_deps:
                out[arch].update(dry_run(arch, ["--no-deps", *no_deps]))
    return out


def problems(lock: dict[str, dict[str, Pin]], resolved: dict[str, dict[str, Pin]]) -> list[str]:
    """What is wrong with the lock given the per-arch resolves (empty: the lock is exact on every arch)."""
    out = []
    pinned = {**lock["apt"], **lock["pip"], **lock["no-deps"]}
    for arch, installs in resolved.items():
        for key, pin in sorted(installs.items()):
            if key not in pinned:
                out.append(f"{arch}: {pin.name}=={pin.version} is installed but not in the lock")
            elif pinned[key].version != pin.version:
                out.append(f"{arch}: {pin.name} resolves to {pin.version}, the lock pins {pinned[key].version}")
    used = set().union(*resolved.values())
    out += [f"{pin.name}=={pin.version} is in the lock's [pip] section but no platform installs it"
            for key, pin in sorted({**lock["pip"], **lock["no-deps"]}.items()) if key not in used]
    return out


def write_pip_section(lock_path: Path, pins: dict[str, Pin]) -> None:
    """Replace the [pip] section's pins, keeping every other line (header, comments, other sections)."""
    lines = lock_path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if (m := SECTION_RE.match(line)) and m["name"] == "pip")
    end = next((i for i in range(start + 1, len(lines)) if SECTION_RE.match(lines[i])), len(lines))
    keep = [line for line in lines[start + 1:end] if line.startswith("#")]
    body = [f"{p.name}=={p.version}" for p in sorted(pins.values(), key=lambda p: canonical(p.name))]
    lines[start + 1:end] = keep + body + ([""] if end < len(lines) else [])
    lock_path.write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--write", action="store_true",
                        help="rewrite the [pip] section from a resolve constrained by the [apt] pins only")
    args = parser.parse_args(argv)
    if reason := registry_problem():
        print(f"onboard_lock: not checked: {reason}", file=sys.stderr)
        return 2
    lock = parse_lock()
    try:
        if args.write:
            fresh = resolve(lock, with_pip_pins=False)
            union = {k: p for installs in fresh.values() for k, p in installs.items()
                     if k not in lock["apt"] and k not in lock["no-deps"]}
            write_pip_section(LOCK, union)
            lock = parse_lock()
        found = problems(lock, resolve(lock))
    except RegistryUnreachable as exc:
        print(f"onboard_lock: not checked: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"onboard_lock: {exc}", file=sys.stderr)
        return 1
    for problem in found:
        print(f"onboard_lock: {problem}", file=sys.stderr)
    if not found:
        total = sum(len(s) for s in lock.values())
        print(f"onboard_lock: {LOCK.name} ({total} pins) resolves exactly for cp{PYTHON_VERSION.replace('.', '')} "
              f"manylinux {' and '.join(ARCHES)}")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
