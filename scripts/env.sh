# Source this file (bash) to work in the project's environment: the venv and the ros2_ws overlay.
#   source scripts/env.sh
# The Makefile targets source it themselves. Run `make setup` first.

_il_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
if [ ! -f "$_il_root/.venv/bin/activate" ] || [ ! -f "$_il_root/ros2_ws/install/setup.bash" ]; then
  echo "env.sh: the environment is not set up yet; run 'make setup' in $_il_root first." >&2
  unset _il_root
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_il_root/.venv/bin/activate"
# In the pip world the venv is the ROS prefix: let ament_index find the wheels' packages (rclpy, std_msgs, ...)
# under the workspace overlay.
case ":${AMENT_PREFIX_PATH:-}:" in *":$VIRTUAL_ENV:"*) ;; *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;; esac
case ":${CMAKE_PREFIX_PATH:-}:" in *":$VIRTUAL_ENV:"*) ;; *) export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" ;; esac
# colcon's setup.bash reads unset variables; allow it under `set -u`.
case $- in *u*) set +u; source "$_il_root/ros2_ws/install/setup.bash"; set -u ;; *) source "$_il_root/ros2_ws/install/setup.bash" ;; esac
# Without a display MuJoCo renders offscreen on the CPU (needs libosmesa6).
if [ -z "${MUJOCO_GL:-}" ] && [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ]; then export MUJOCO_GL=osmesa; fi
# Jazzy's rclpy does not check field sizes unless asked: without this a publisher filling 11 values into a
# float64[12] sends a 12th read from past the list. Every project process checks them (processes.py, launch files).
export ROS_PYTHON_CHECK_FIELDS=1
unset _il_root
# torch's OpenMP threads spin while they wait; on a shared machine that made the PPO update ~10x slower
# (impaired_loco/train/__init__.py sets the same for training run outside this environment).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
