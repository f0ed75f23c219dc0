"""Rewrite the build-machine paths baked into the ROS wheels' exported CMake files.

The ``ros-*`` wheels are built in a manylinux container whose interpreter lives in
``/opt/python/cpXY-cpXY``; their exported CMake targets (``$VIRTUAL_ENV/share/*/cmake/*.cmake``)
still name that interpreter's include dir and site-packages, and CMake refuses imported targets
with non-existent include paths. This script points them at the running interpreter and venv.

Idempotent: a file is written only when it still contains a build-machine path.
Usage: python scripts/fix_ros_wheel_cmake.py [PREFIX]   (PREFIX defaults to sys.prefix)
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

_INCLUDE = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")
_SITE_PACKAGES = re.compile(r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages")


def fix(prefix: Path) -> list[Path]:
    """Rewrite the paths under ``prefix/share/*/cmake``; return the files that changed."""
    include = sysconfig.get_paths()["include"]
    site_packages = sysconfig.get_paths()["purelib"]
    changed = []
    for path in sorted(prefix.glob("share/*/cmake/*.cmake")):
        text = path.read_text()
        new = _SITE_PACKAGES.sub(site_packages, _INCLUDE.sub(include, text))
        if new != text:
            path.write_text(new)
            changed.append(path)
    return changed


def main() -> int:
    prefix = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(sys.prefix)
    changed = fix(prefix)
    if changed:
        print(f"fix_ros_wheel_cmake: rewrote build-machine paths in {len(changed)} CMake files under {prefix}/share")
    return 0


if __name__ == "__main__":
    sys.exit(main())
