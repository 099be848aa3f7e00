#!/usr/bin/env bash
# The main job: set up, start the bi3d stack (sim bridge, policy server, planner, recorder)
# as separate processes over DDS on loopback, run a short closed-loop evaluation of the
# shipped checkpoint on the PerAct2 benchmark's evaluation episodes (its seeds and variations,
# bi3d.eval.benchmark), record every episode to an MCAP bag, and print the success table.
#
#   scripts/run_stack.sh [--checkpoint PT] [--tasks "a b"] [--episodes N] [--out DIR]
#                        [--step-limit N] [--split eval|eval_unseen] [--sim-time]
#                        [--config DIR]
#
# Each node reads its parameters from DIR/<node>.yaml (default config/, the standard
# --params-file format); the options above override the values they name. --sim-time runs
# every node on the simulation's /clock (use_sim_time).
#
# Ctrl-C (or the end of the evaluation) stops every node cleanly; bags are finalised.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CHECKPOINT="$ROOT/checkpoints/bi3d_peract2_cpu.pt"
OUT="$ROOT/runs/$(date +%Y%m%d_%H%M%S)"
EPISODES=1  # per task: the shipped checkpoint knows all 13 tasks
TASKS=""
STEP_LIMIT=25  # PerAct2 keypose limit
SPLIT=eval
CONFIG="$ROOT/config"
SIM_TIME=false
while [[ $# -gt 0 ]]; do
  case "$1" in
    --checkpoint) CHECKPOINT="$2"; shift 2 ;;
    --tasks) TASKS="$2"; shift 2 ;;
    --episodes) EPISODES="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --step-limit) STEP_LIMIT="$2"; shift 2 ;;
    --split) SPLIT="$2"; shift 2 ;;
    --sim-time) SIM_TIME=true; shift ;;
    --config) CONFIG="$2"; shift 2 ;;
    -h|--help) sed -n 2,15p "$0"; exit 0 ;;
    *) echo "unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done

bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
mkdir -p "$OUT"
if [[ -z "$TASKS" ]]; then  # the tasks the checkpoint was trained on
  TASKS="$(python -m bi3d.policy.checkpoint_info --tasks "$CHECKPOINT")"
fi
IMAGE_SIZE="$(python -m bi3d.policy.checkpoint_info --image-size "$CHECKPOINT")"
# The simulator renders only the views the policy reads (the bags record those).
CAMERAS="$(python -m bi3d.policy.checkpoint_info --cameras "$CHECKPOINT")"

pids=()
stop_all() {  # SIGINT to each node's process group (ros2 run does not forward it), then
  # SIGTERM and SIGKILL for a node still up after 20 s; every bag is finalised on SIGINT.
  trap - EXIT INT TERM
  local pid
  for pid in "${pids[@]}"; do kill -INT -- "-$pid" 2>/dev/null || true; done
  for _ in $(seq 200); do
    local alive=0
    for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [[ $alive == 0 ]] && break
    sleep 0.1
  done
  for pid in "${pids[@]}"; do kill -TERM -- "-$pid" 2>/dev/null || true; done
  sleep 0.5
  for pid in "${pids[@]}"; do kill -KILL -- "-$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
}
trap stop_all EXIT INT TERM
start() {  # start NAME [ros args]: one node in its own process group, log in $OUT; its
  # parameter file first, so the -p arguments after it win
  local name="$1"; shift
  setsid "$ROOT/scripts/run_node.sh" "$name" --ros-args --params-file "$CONFIG/$name.yaml" \
    -p use_sim_time:="$SIM_TIME" "$@" >"$OUT/$name.log" 2>&1 &
  pids+=($!)
}

echo "[run_stack] $OUT  (ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-0}, discovery ${ROS_AUTOMATIC_DISCOVERY_RANGE})"
start recorder -p output_dir:="$OUT/bags" -p "metadata:=[checkpoint=$CHECKPOINT]"
start sim_bridge -p image_size:="$IMAGE_SIZE" -p cameras:="$CAMERAS" -p step_limit:="$STEP_LIMIT" -p recorder_node:=recorder
start planner
start policy -p checkpoint:="$CHECKPOINT"

# shellcheck disable=SC2086  # TASKS is a list of names
# Exit 3: some episode was not recorded whole (it says which); the bags are listed anyway.
rc=0
bi3d_evaluate --benchmark peract2 --split "$SPLIT" --tasks $TASKS --episodes "$EPISODES" \
  --out "$OUT/eval" --require-recorder --title "closed loop, $(basename "$CHECKPOINT")" || rc=$?
stop_all
bi3d_bag_info "$OUT"/bags/* | grep -E "^(bag|messages|metadata)" || true
echo "[run_stack] success table: $OUT/eval/results.md, bags: $OUT/bags"
exit "$rc"
