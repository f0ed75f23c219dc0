"""Host-only discovery without Fast DDS's shared-memory transport, for every node of the stack however it is
started (the project's CLI, `ros2 launch`, `ros2 run`, a container, a supervisor).

rmw_fastrtps always adds the shared-memory transport for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, and a
participant that discovers a newcomer through it stops its own sends for ~0.33 s now and then: the sim bridge's
/low_state stopped that long in 5 of 22 start-ups of the stack, and 2 autostarts ended in damping (the policy node
damps after 0.25 s without state); none of 22 with this translation (benchmarks/discovery_startup.json). The
project's Fast DDS profile (config/fastdds_localhost_udp.xml) is the same host-only discovery over UDP alone.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from ament_index_python.packages import get_package_share_directory

PROFILE = "fastdds_localhost_udp.xml"
FAST_DDS = ("rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")  # rmw_fastrtps_cpp is Jazzy's default


def profile_path() -> Path:
    """The installed UDP-only profile."""
    return Path(get_package_share_directory("impaired_loco_ros")) / "config" / PROFILE


def udp_instead_of_localhost(env: Mapping[str, str]) -> dict[str, str]:
    """The variables that turn LOCALHOST discovery into the project's profile: {} unless the range is LOCALHOST,
    the middleware Fast DDS and no profile file chosen already (a user's own profile is left alone)."""
    if (env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST" or env.get("FASTRTPS_DEFAULT_PROFILES_FILE")
            or env.get("RMW_IMPLEMENTATION", FAST_DDS[0]) not in FAST_DDS):
        return {}
    return {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT", "FASTRTPS_DEFAULT_PROFILES_FILE": str(profile_path())}
