"""Where each task's bodies stand after reset over a protocol split: the ranges the
benchmark documents, measured rather than asserted.

    python -m bi3d.sim.placement_ranges --tasks push_box lift_tray --split train
    python -m bi3d.sim.placement_ranges --out docs/results/benchmark/placement_ranges.md

For every task body (its base pose after the settle frames of ``Task.reset``): the x and
y range and the yaw range over the split's episodes, and the mean number of placements
drawn per reset (1 + those rejected on IK reach). Rows are Markdown.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from bi3d.eval.benchmark import BENCHMARKS, Split
from bi3d.sim.config import SceneConfig
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks import make_task

HEADER = ("| task | body | x (m) | y (m) | yaw (deg) | draws per reset |\n"
          "|---|---|---|---|---|---:|")


def placement_rows(task_name: str, split: Split, benchmark: str = "peract2",
                   count: int | None = None) -> list[str]:
    """Markdown rows (one per body) of ``task_name``'s reset poses over ``split``."""
    protocol = BENCHMARKS[benchmark]
    scene = BimanualScene(SceneConfig())
    task = make_task(task_name)
    poses: dict[str, list[tuple[float, float, float]]] = defaultdict(list)
    draws = []
    try:
        for ep in tqdm(protocol.episodes(split, [task_name], count=count), desc=task_name,
                       leave=False):
            task.reset(scene, ep.variation, ep.seed)
            draws.append(task.draws)
            for body in scene.bodies:
                pose = scene.body_pose(body)
                yaw = Rotation.from_quat(pose.orientation_xyzw).as_euler("ZYX")[0]
                poses[body].append((*pose.position[:2], np.degrees(yaw)))
    finally:
        scene.close()
    rows = []
    for body, values in poses.items():
        x, y, yaw = np.asarray(values).T
        rows.append(f"| {task_name} | {body} | {x.min():.3f}..{x.max():.3f} | "
                    f"{y.min():.3f}..{y.max():.3f} | {yaw.min():.0f}..{yaw.max():.0f} | "
                    f"{np.mean(draws):.2f} |")
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--benchmark", default="peract2", choices=sorted(BENCHMARKS))
    ap.add_argument("--split", default=Split.TRAIN.value, choices=[s.value for s in Split])
    ap.add_argument("--tasks", nargs="+")
    ap.add_argument("--episodes", type=int, help="per task (default: the split's all)")
    ap.add_argument("--out", help="write the Markdown table here as well")
    args = ap.parse_args(argv)
    tasks = args.tasks or list(BENCHMARKS[args.benchmark].tasks)
    lines = [HEADER]
    for name in tqdm(tasks, desc="tasks"):
        lines.extend(placement_rows(name, Split(args.split), args.benchmark, args.episodes))
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if args.out:
        with open(args.out, "w") as f:
            f.write(f"`python -m bi3d.sim.placement_ranges --split {args.split}`\n\n{text}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
