"""``bi3d_offline_eval``: replay recorded observations to a policy, score its keyposes.

Every (observation k, recorded keypose k) pair of the bags is given to the policy; each
predicted keypose is scored against the recorded one: position error, success within
``--threshold`` (default 5 cm), rotation error, gripper accuracy, per task and overall,
on the arms the policy drives and the task's suite scores (only the acting right arm in the
one-arm VLM suite: ``bi3d.eval.benchmark.scored_arms``),
and next to it the VLMbench re-implementation's voxel metric: within ``--voxel-threshold``
voxels (default 5.2) of a ``--voxel-grid``³ grid (default 100) over ``--voxel-volume``
(default ``bi3d.sim.workspace.ACTION_VOLUME``, the 1 m cube: 5.2 voxels = 5.2 cm), the same
for every policy whatever its own grid.
Any policy the checkpoint names runs (``bi3d.policy.loading``). Writes offline.md /
offline.json into ``--out``.

    bi3d_offline_eval --checkpoint checkpoints/bi3d_cpu.pt --bags data/demos/heldout --out r
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from tqdm import tqdm

from bi3d.data.bags import find_bags, find_task_bags
from bi3d.data.demos import read_episode_samples
from bi3d.eval.benchmark import scored_arms
from bi3d.eval.keypose_views import save_prediction_views
from bi3d.eval.offline import markdown_scores, score_keypose, summarize_scores, voxel_edges
from bi3d.policy.config import MAX_CANDIDATES
from bi3d.policy.loading import load_policy
from bi3d.sim.workspace import ACTION_VOLUME


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, type=Path)
    parser.add_argument("--bags", nargs="+", required=True, type=Path)
    parser.add_argument("--tasks", nargs="+",
                        help="only the bags of these tasks (their metadata's task; each "
                             "must have one; default: every bag)")
    parser.add_argument("--threshold", type=float, default=0.05, help="metres")
    parser.add_argument("--voxel-threshold", type=float, default=5.2,
                        help="voxels (VLMbench re-implementation of PerAct: 5.2 at 100³)")
    parser.add_argument("--voxel-grid", type=int, default=100,
                        help="voxels per side of the grid the voxel threshold counts in")
    parser.add_argument("--voxel-volume", type=float, nargs=6, default=list(ACTION_VOLUME),
                        metavar=("XMIN", "YMIN", "ZMIN", "XMAX", "YMAX", "ZMAX"),
                        help="world box (m) the voxel grid spans (default: the 1 m cube "
                             "over the workspace, PerAct's action volume)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--candidates", type=int,
                        help="a diffusion policy's keypose pairs per observation, answering "
                             "their medoid (default: the checkpoint's)")
    parser.add_argument("--pictures", type=int, default=4,
                        help="save camera views with predicted keyposes for this many bags")
    args = parser.parse_args(argv)
    if args.candidates is not None and not 1 <= args.candidates <= MAX_CANDIDATES:
        parser.error(f"--candidates must be in [1, {MAX_CANDIDATES}]")
    try:
        bags = find_task_bags(args.bags, args.tasks) if args.tasks else find_bags(args.bags)
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(args.threads)
    policy = load_policy(args.checkpoint, args.device, args.candidates)
    arms = tuple(getattr(policy.cfg, "arm_indices", (0, 1)))
    # One volume for every policy, whatever its own grid: the numbers stay comparable.
    volume = tuple(args.voxel_volume)
    edges = voxel_edges(volume, args.voxel_grid)
    scores = []
    args.out.mkdir(parents=True, exist_ok=True)
    pictured: set[str] = set()
    for i, bag in enumerate(tqdm(bags, desc="bags", unit="bag")):
        policy.reset()
        for obs, recorded in read_episode_samples(bag):
            predicted = policy.predict(obs)
            scores.append(score_keypose(obs.task, predicted, recorded,
                                        scored_arms(obs.task, arms), edges, obs.step))
            # One picture per task (at step 1, where the hands reach the object) up to N.
            if obs.step == 1 and obs.task not in pictured and len(pictured) < args.pictures:
                pictured.add(obs.task)
                # A voxel policy's picture also shows its Q-volume's best voxels.
                best = getattr(policy, "best_voxels", None)
                save_prediction_views(obs, predicted, recorded,
                                      args.out / f"prediction_{obs.task}_{i}.png",
                                      best(obs) if best is not None else None)
    summary = summarize_scores(scores, args.threshold, args.voxel_threshold)
    summary["voxel_volume"] = list(volume)
    summary["voxel_size_m"] = edges.tolist()
    command = "bi3d_offline_eval " + shlex.join(argv if argv is not None else sys.argv[1:])
    title = f"offline keypose accuracy, {args.checkpoint.name} on {len(bags)} bags"
    vox = (f"\nVoxels: {args.voxel_grid}³ over the action volume {list(volume)} m, "
           f"{' x '.join(f'{100 * e:.2f}' for e in edges)} cm each.\n")
    text = (markdown_scores(summary, title) + vox
            + f"\nProduced by:\n\n```bash\n{command}\n```\n")
    (args.out / "offline.md").write_text(text)
    (args.out / "offline.json").write_text(json.dumps(
        {"command": command, "checkpoint": str(args.checkpoint), "summary": summary}, indent=2))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
