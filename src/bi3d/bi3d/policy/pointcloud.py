"""Depth back-projection, feature-resolution subsampling and farthest-point sampling."""

from __future__ import annotations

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
    are only chosen once every valid point is taken.
    """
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
