#!/usr/bin/env bash
# Run a command inside the skillblend environment: the venv, the colcon install space, and
# ROS settings that keep runs on this machine from seeing each other.
#   tools/env.sh <command> [args...]
set -e
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export VIRTUAL_ENV="$ROOT/.venv"
export PATH="$ROOT/.venv/bin:$PATH"
export AMENT_PREFIX_PATH="$ROOT/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$ROOT/.venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
if [ -f "$ROOT/install/setup.bash" ]; then
  # setup.bash reads unset variables
  set +u
  # shellcheck disable=SC1091
  source "$ROOT/install/setup.bash"
fi
# The user-facing commands (`skillblend`, `skillblend-import`) live where `ros2 run` looks for
# them, lib/<package>; put those two folders on PATH for installs without the ros2 CLI.
export PATH="$ROOT/install/skillblend_bringup/lib/skillblend_bringup:$ROOT/install/skillblend_lfd/lib/skillblend_lfd:$PATH"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$ROOT/build/ros_log}"
# MuJoCo's GL backend, read once when mujoco is imported: headless EGL for offscreen rendering
# (tests, report frames and animations). The driver chooses glfw itself for its live viewer
# (sim.viewer), through skillblend_sim.gl.configure; importing skillblend_sim sets nothing.
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYTHONDONTWRITEBYTECODE=1
# A parent bootstrapped by ros-wheels-bootstrapper passes its guard on; clear it so the
# child re-execs with this environment's LD_LIBRARY_PATH.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE
exec "$@"
