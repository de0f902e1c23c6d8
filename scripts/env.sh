# Sourced by panto scripts: ROS environment that needs no sourcing of a ROS install.
# ROS logs go under runs/ (never ~/.ros), and discovery stays on this machine.
_panto_repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export HOME=${HOME:-$_panto_repo}
export ROS_LOG_DIR=${ROS_LOG_DIR:-$_panto_repo/runs/ros_log}
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
export PATH="$_panto_repo/.venv/bin:$PATH"
mkdir -p "$ROS_LOG_DIR"
