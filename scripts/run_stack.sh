#!/usr/bin/env bash
# The main job: set up the environment, start the bi3d nodes as separate processes over
# DDS on loopback, record everything to an MCAP bag, and print what was recorded.
#   scripts/run_stack.sh [--out DIR]
# Ctrl-C stops every node cleanly; the bag is finalised either way.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="$ROOT/runs/$(date +%Y%m%d_%H%M%S)"
while [[ $# -gt 0 ]]; do
  case "$1" in
    --out) OUT="$2"; shift 2 ;;
    *) echo "usage: $0 [--out DIR]" >&2; exit 2 ;;
  esac
done

bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
mkdir -p "$OUT"
pids=()
stop_all() {
  for pid in "${pids[@]}"; do kill -INT "$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
}
trap stop_all EXIT INT TERM

echo "[run_stack] logs and bags in $OUT (ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-0}, discovery ${ROS_AUTOMATIC_DISCOVERY_RANGE})"
"$ROOT/scripts/run_node.sh" recorder --ros-args -p bag_path:="$OUT/bag" \
  -p "metadata:=[job=transport_check]" >"$OUT/recorder.log" 2>&1 &
pids+=($!)
# Until the simulator, planner and policy land, the stack is the transport check: five
# 256x256 RGB-D views plus a bimanual keypose per message, recorded by a second process.
"$ROOT/scripts/run_node.sh" sample_publisher --ros-args -p count:=5 -p rate_hz:=5.0 \
  2>&1 | tee "$OUT/sample_publisher.log"
stop_all
trap - EXIT INT TERM
bi3d_bag_info "$OUT/bag"
