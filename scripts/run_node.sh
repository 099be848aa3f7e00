#!/usr/bin/env bash
# Start one bi3d node by name, the way a ROS user would:
#   scripts/run_node.sh NAME [--ros-args -p param:=value ...]
# NAME: sim_bridge | policy | planner | recorder | sample_publisher
# Nodes start with `ros2 run PKG EXE` when the ros2 CLI and the package are found (a full
# ROS 2 install + colcon workspace), else with the package's console script.
# Arguments after NAME are passed through unchanged.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"

usage() { echo "usage: $0 {sim_bridge|policy|planner|recorder|sample_publisher} [args...]" >&2; exit 2; }
[[ $# -ge 1 ]] || usage
name="$1"; shift

case "$name" in
  sim_bridge) package=sim_bridge_node; executable=sim_bridge_node ;;
  policy) package=bi3d_policy_node; executable=bi3d_policy_node ;;
  planner) package=planner_node; executable=planner_node ;;
  recorder) package=bi3d_ros; executable=bi3d_recorder ;;
  sample_publisher) package=bi3d_ros; executable=bi3d_sample_publisher ;;
  *) echo "unknown node '$name'" >&2; usage ;;
esac

if command -v ros2 >/dev/null 2>&1 && ros2 pkg prefix "$package" >/dev/null 2>&1; then
  exec ros2 run "$package" "$executable" "$@"
fi
exec "$executable" "$@"
