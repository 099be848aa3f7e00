"""Depth back-projection, feature-resolution subsampling and farthest-point sampling."""

from __future__ import annotations

import fpsample
import numpy as np
import torch
from torch import Tensor


def backproject_depth(depth: Tensor, intrinsics: Tensor, cam_to_world: Tensor) -> Tensor:
    """World-frame point of every pixel.

    depth: (B, N, H, W) metres along the optical axis; intrinsics: (B, N, 3, 3);
    cam_to_world: (B, N, 4, 4) optical frame (x right, y down, z forward) in world.
    Returns (B, N, 3, H, W). Pixel (row i, col j) has image coordinates (u, v) = (j, i).
    """
    B, N, H, W = depth.shape
    v, u = torch.meshgrid(
        torch.arange(H, dtype=depth.dtype, device=depth.device),
        torch.arange(W, dtype=depth.dtype, device=depth.device),
        indexing="ij",
    )
    pix = torch.stack([u, v, torch.ones_like(u)], dim=0).reshape(3, H * W)  # (3, HW)
    rays = torch.linalg.inv(intrinsics) @ pix  # (B, N, 3, HW), z component 1
    cam = rays * depth.reshape(B, N, 1, H * W)
    world = cam_to_world[..., :3, :3] @ cam + cam_to_world[..., :3, 3:4]
    return world.reshape(B, N, 3, H, W)


def subsample_points(xyz: Tensor, stride: int, mode: str = "center") -> Tensor:
    """(B, N, 3, H, W) -> (B, N, 3, H/stride, W/stride): one point per feature pixel.

    "center" takes the patch's centre pixel (no foreground/background mixing at depth
    edges); "average" averages the patch's points.
    """
    B, N, _, H, W = xyz.shape
    if mode == "center":
        return xyz[..., stride // 2 :: stride, stride // 2 :: stride]
    pooled = torch.nn.functional.avg_pool2d(xyz.reshape(B * N, 3, H, W), stride)
    return pooled.reshape(B, N, 3, H // stride, W // stride)


def farthest_point_sampling(points: Tensor, k: int, valid: Tensor | None = None) -> Tensor:
    """Indices (B, k) of ``k`` farthest-point-sampled points of (B, P, 3).

    Deterministic: starts at the first valid point. Invalid points (``valid`` (B, P) False)
    are only chosen once every valid point is taken, in index order.

    float32 on the CPU runs each sample's loop in fpsample's C++ (vanilla FPS, which
    computes in float32), with the same picks as the tensor loop, ties included; there the
    tensor loop's k steps of small ops made it the largest single cost of a
    frozen-backbone training iteration (bench/bench_fps.py). Elsewhere (CUDA, float64)
    the tensor loop runs the whole batch at once.
    """
    if points.device.type == "cpu" and points.dtype == torch.float32:
        return _fps_cpu(points, k, valid)
    return _fps_tensor_loop(points, k, valid)


def _fps_cpu(points: Tensor, k: int, valid: Tensor | None) -> Tensor:
    """farthest_point_sampling with fpsample, one sample at a time: (B, P, 3) -> (B, k).

    What the tensor loop does, step for step: of coincident points (a nearest-neighbour
    zoom repeats points) the first is taken and the others only once every distinct valid
    point is (their distance is then 0), in index order, then the invalid points. fpsample
    alone would repeat indices there, so it runs on the distinct points only."""
    B, P, _ = points.shape
    if not 1 <= k <= P:
        raise ValueError(f"farthest_point_sampling: k={k} must be in [1, {P}]")
    pts = points.detach().numpy()
    ok = np.ones((B, P), bool) if valid is None else valid.numpy().astype(bool)
    out = np.empty((B, k), np.int64)
    for b in range(B):
        inside = np.flatnonzero(ok[b])
        chosen = inside[:0]
        if len(inside) > 0:
            _, first = np.unique(pts[b, inside], axis=0, return_index=True)
            distinct = inside[np.sort(first)]
            # Reversed: fpsample takes the last of tied farthest points, the tensor loop
            # (argmax) the first; in reverse order they agree. The start: the first point.
            distinct = distinct[::-1]
            picks = fpsample.fps_sampling(np.ascontiguousarray(pts[b, distinct]),
                                          min(k, len(distinct)), start_idx=len(distinct) - 1)
            chosen = distinct[picks.astype(np.int64)]
        repeats = np.setdiff1d(inside, chosen)[: k - len(chosen)]  # setdiff1d sorts
        rest = np.flatnonzero(~ok[b])[: k - len(chosen) - len(repeats)]
        out[b] = np.concatenate([chosen, repeats, rest])
    return torch.from_numpy(out)


def _fps_tensor_loop(points: Tensor, k: int, valid: Tensor | None) -> Tensor:
    """farthest_point_sampling as k steps of batched tensor ops: (B, P, 3) -> (B, k)."""
    B, P, _ = points.shape
    if valid is None:
        valid = torch.ones(B, P, dtype=torch.bool, device=points.device)
    # Invalid points keep distance -1 so they never win the argmax while a valid one is left.
    min_dist = torch.where(valid, torch.full_like(valid, float("inf"), dtype=points.dtype), -1.0)
    idx = torch.empty(B, k, dtype=torch.long, device=points.device)
    current = valid.to(torch.int8).argmax(dim=1)  # first valid (0 if none)
    batch = torch.arange(B, device=points.device)
    for i in range(k):
        idx[:, i] = current
        d = ((points - points[batch, current].unsqueeze(1)) ** 2).sum(-1)
        min_dist = torch.where(valid, torch.minimum(min_dist, d), min_dist)
        min_dist[batch, current] = -2.0 - i  # taken: below every untaken point
        current = min_dist.argmax(dim=1)
    return idx


def inside_bounds(points: Tensor, bounds: Tensor) -> Tensor:
    """(..., 3) points, bounds (6,) xyz min then max -> (...,) bool."""
    return ((points >= bounds[:3]) & (points <= bounds[3:])).all(-1)
