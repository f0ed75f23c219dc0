"""Image build step: stop when apt's Python packages differ from the [apt] pins of requirements-onboard.lock.

    /usr/bin/python3 docker/check_apt_pins.py requirements-onboard.lock   (after apt: apt's versions)
    python3 docker/check_apt_pins.py requirements-onboard.lock            (in the venv, after pip: none shadowed)

pip, in the venv with system site packages, takes those pins as constraints: a pin that differs from apt's
version would make it install a second copy over apt's (what ROS's own tools were built and tested with). A
noble update that moves one of them is a lock to update, which this says, not an image that half works.
Standard library only: it runs before anything is installed with pip.
"""

from __future__ import annotations

import re
import sys
from importlib import metadata
from pathlib import Path

APT_PIN = re.compile(r"^(?P<name>[A-Za-z0-9._-]+)==(?P<version>\S+)\s+#\s*apt\s+(?P<deb>\S+)\s+(?P<debver>\S+)")


def main(lock: str) -> int:
    pins = [m for line in Path(lock).read_text().splitlines() if (m := APT_PIN.match(line))]
    bad = []
    for pin in pins:
        try:
            found = metadata.version(pin["name"])
        except metadata.PackageNotFoundError:
            found = "not installed"
        if found != pin["version"]:
            bad.append(f"{pin['name']}: {found} here (apt package {pin['deb']}), the lock pins {pin['version']}")
    for line in bad:
        print(f"check_apt_pins: {line}", file=sys.stderr)
    if bad:
        print(f"check_apt_pins: update the [apt] section of {lock}, then run python scripts/onboard_lock.py --write",
              file=sys.stderr)
        return 1
    print(f"check_apt_pins: {len(pins)} apt Python packages at their pinned versions")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
