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
# A command under `chrt --fifo N` (compose's sim service, as the CLI's bringup starts it where allowed): where
# this host refuses SCHED_FIFO (no CAP_SYS_NICE or rtprio limit, or real-time group scheduling with no budget
# for the container), the node starts at normal priority with one line instead of not starting at all.
if [[ "${1:-}" == chrt && "${2:-}" == --fifo ]] && ! chrt --fifo "${3:-}" true 2>/dev/null; then
  echo "entrypoint: SCHED_FIFO priority ${3:-} refused here; starting ${4##*/} at normal priority" >&2
  shift 3
fi
exec "$@"
