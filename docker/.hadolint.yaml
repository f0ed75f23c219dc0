# hadolint configuration for docker/Dockerfile.* (tests/test_onboard_image.py runs hadolint with it).
ignored:
  # Pin versions in apt-get install: the apt packages are pinned where it matters, at the Python level, by
  # requirements-onboard.lock, and the build checks them (docker/check_apt_pins.py). Pinning Debian versions
  # would break the build at every noble security update, which removes the superseded version from the archive.
  - DL3008
