"""Farthest-point sampling of the context tokens: fpsample's C++ loop (what
``bi3d.policy.pointcloud.farthest_point_sampling`` runs for float32 on the CPU) against the
batched tensor loop (what it runs elsewhere), in one run, on the same points.

    source scripts/env.sh
    python bench/bench_fps.py --threads 1
    python bench/bench_fps.py --batch 16 1 --repeats 20 --out /tmp/fps.md

The points are the cpu preset's: five 128x128 cameras of synthetic scenes
(``bi3d.policy.synthetic``), one point per 1/8 feature pixel (1280), those inside the
preset's scene box valid, 256 sampled. Batch 16 is a training iteration's, 1 a keypose's.
Both implementations are checked to pick the same indices first. Prints a markdown table:
median ms per call and the tensor loop's time over the library's.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

from bi3d.geometry import pose_to_matrix
from bi3d.policy.config import preset
from bi3d.policy.pointcloud import (
    _fps_cpu,
    _fps_tensor_loop,
    backproject_depth,
    inside_bounds,
    subsample_points,
)
from bi3d.policy.synthetic import make_sample
from bi3d.policy.vision import STRIDE


def scene_points(batch: int, image_size: int, bounds: torch.Tensor) -> tuple:
    """(B, P, 3) float32 world points of ``batch`` synthetic scenes and their (B, P) mask."""
    clouds = []
    for seed in range(batch):
        cams = make_sample(seed, image_size=image_size)[0].cameras
        depth = torch.stack([torch.from_numpy(c.depth) for c in cams])[None].float()
        K = torch.stack([torch.from_numpy(c.intrinsics) for c in cams])[None].float()
        T = torch.stack([torch.from_numpy(pose_to_matrix(c.pose.position,
                                                         c.pose.orientation_xyzw))
                         for c in cams])[None].float()
        pts = subsample_points(backproject_depth(depth, K, T), STRIDE)
        clouds.append(pts.permute(0, 1, 3, 4, 2).reshape(-1, 3))
    points = torch.stack(clouds)
    return points, inside_bounds(points, bounds)


def median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, nargs="+", default=[16, 1])
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument("--out", type=Path, help="also write the table here")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    vision = preset("cpu").vision
    bounds = torch.tensor(vision.scene_bounds)
    k = vision.context_tokens
    lines = [f"## bench_fps ({args.threads} thread(s), {k} of "
             f"{len(vision.cameras) * (vision.image_size // STRIDE) ** 2} points)", "",
             "| batch | tensor loop ms | fpsample ms | ratio |", "|---:|---:|---:|---:|"]
    for batch in args.batch:
        points, valid = scene_points(batch, vision.image_size, bounds)
        if not torch.equal(_fps_cpu(points, k, valid), _fps_tensor_loop(points, k, valid)):
            raise SystemExit("bench_fps: the two implementations picked different points")
        loop = median_ms(lambda p=points, v=valid: _fps_tensor_loop(p, k, v), args.repeats)
        lib = median_ms(lambda p=points, v=valid: _fps_cpu(p, k, v), args.repeats)
        lines.append(f"| {batch} | {loop:.1f} | {lib:.1f} | {loop / lib:.1f}x |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
