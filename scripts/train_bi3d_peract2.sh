#!/usr/bin/env bash
# Train the 13-task Bi3D checkpoint, checkpoints/bi3d_peract2_cpu.pt, from the PerAct2-grade
# benchmark's training demos (100 per task, the protocol's training seeds): generate the
# demos, train the cpu preset on two CPU threads from the front and both wrist cameras,
# export the final weights (the shipped checkpoint is this script's output:
# docs/results/bi3d_peract2 has its run and results).
#
#   scripts/train_bi3d_peract2.sh [--cache DIR] [--iterations N] [--out PT]
#
# Every stage resumes: demos already in the cache are kept (bi3d_generate_demos skips
# finished bags), and the training continues from its last checkpoint (--resume), so an
# interrupted run ends where an uninterrupted one would. The cache (about 6 GB of demos and
# the run's checkpoints) stays outside the work tree, in ~/.cache/bi3d by default.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ITERATIONS=18000
OUT_PT="$ROOT/checkpoints/bi3d_peract2_cpu.pt"
USAGE_LINES="2,13p"
# shellcheck source=scripts/train_common.sh
source "$ROOT/scripts/train_common.sh"
RUN="$CACHE/runs/peract2_cpu_grounded_three_cameras_18k"
# The context box is the workspace (x 0.30-0.65, y -0.25-0.25) widened by PerAct's SE(3)
# augmentation reach, from 3 cm under the table top (z 0.625) to 0.7 m above it: the box
# the 4-task ablation rows were measured in. No SE(3) augmentation: at this budget it cost
# 22 points of closed-loop success there. The first keypose is found from the scene by
# the grounding options: language FiLM of the CNN, the keypose heatmap and its anchors,
# counterfactual instructions and the scene position embedding (together they ground 16
# of 20 held-out lift_ball scenes where every other variant grounded at most 3; both
# measurements are in docs/results/ablation). Three of the five views, front and both
# wrists (3D FlowMatch Actor's), make an iteration about half as costly for the same
# score at the same iterations, so the 3-hour budget holds 18000 of them. Every 3000th
# checkpoint is kept for the learning curve.
OMP_NUM_THREADS=2 HF_HUB_OFFLINE=1 bi3d_train --bags "$DEMOS" --out "$RUN" --preset cpu \
  --iterations "$ITERATIONS" --prediction sample --lr-schedule cosine \
  --scene-bounds 0.1 -0.45 0.595 0.85 0.45 1.325 \
  --se3-translation 0 0 0 --se3-yaw 0 --sampling task_balanced \
  --language-film --heatmap-loss 1 --heatmap-anchors --counterfactual-instructions \
  --scene-position-embedding --cameras front left_wrist right_wrist \
  --checkpoint-every 250 --keep-every 3000 --threads 2 --resume
python -m bi3d.policy.export "$RUN/checkpoint_last.pt" "$OUT_PT"
