#!/bin/bash
# Entrypoint of the onboard image, run by tini (PID 1, which forwards SIGTERM/SIGINT and reaps zombies): source
# ROS and the workspace, then replace this shell by the command, so the signal tini forwards reaches the node's
# own handler (impaired_loco_ros.node_main.run_node: the recorder closes its bag, a bridge sends damping).
# Never `ros2 run` here: it would stand between tini and the node without passing SIGTERM on.
# ROS_SETUP / WORKSPACE_SETUP: the files to source (tests point them at the pip world's equivalents).
set -eo pipefail
# shellcheck source=/dev/null
source "${ROS_SETUP:-/opt/ros/jazzy/setup.bash}"
# shellcheck source=/dev/null
source "${WORKSPACE_SETUP:-/opt/impaired_loco/ros2_ws/install/setup.bash}"
exec "$@"
