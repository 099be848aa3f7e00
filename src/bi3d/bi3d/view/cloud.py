"""Depth back-projection and the fused point cloud of an observation, in numpy.

The math is ``bi3d.policy.pointcloud.backproject_depth``'s (the points the policy's 3D
tokens sit on), written again in numpy because the viewer is a core tool without torch
(torch is the ``policy`` extra); tests check the two agree. Pixel (row i, col j) has image
coordinates (u, v) = (j, i); depth is metres along the optical axis (x right, y down,
z forward), the camera pose is that optical frame in world.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bi3d.geometry import pose_to_matrix
from bi3d.sim.config import DEPTH_FAR
from bi3d.types import CameraFrame

# Depth at or past this share of the far plane is "nothing hit" (the sim writes the far
# plane there, float32); 0 is "no return" (the synthetic scenes, other sensors).
FAR_FRACTION = 1.0 - 1e-3


def backproject(depth: np.ndarray, intrinsics: np.ndarray, cam_to_world: np.ndarray
                ) -> np.ndarray:
    """World point (H, W, 3) of every pixel of ``depth`` (H, W), for K (3, 3) and the
    optical frame's pose (4, 4)."""
    H, W = depth.shape
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    pix = np.stack([u, v, np.ones_like(u)], axis=-1)  # (H, W, 3)
    rays = pix @ np.linalg.inv(np.asarray(intrinsics, dtype=np.float64)).T  # z component 1
    cam = rays * np.asarray(depth, dtype=np.float64)[..., None]
    return cam @ cam_to_world[:3, :3].T + cam_to_world[:3, 3]


@dataclass
class FusedCloud:
    """Points of all cameras in world, with their pixel colours and source camera."""

    points: np.ndarray  # (P, 3) float32, m
    colors: np.ndarray  # (P, 3) uint8
    camera_index: np.ndarray  # (P,) int: index into the cameras it was fused from


def fused_cloud(cameras: Sequence[CameraFrame], stride: int = 1,
                bounds: Sequence[float] | None = None, far: float = DEPTH_FAR) -> FusedCloud:
    """Back-project every camera's valid depth (finite, > 0, short of the far plane) and
    keep the points inside ``bounds`` (xmin, ymin, zmin, xmax, ymax, zmax; None keeps
    all). ``stride`` keeps every stride-th pixel in each direction, starting at stride // 2
    (the centre pixel of each patch, as the policy's "center" subsampling)."""
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    if bounds is not None and len(bounds) != 6:
        raise ValueError(f"bounds must be (xmin, ymin, zmin, xmax, ymax, zmax), got {bounds}")
    points, colors, index = [], [], []
    off = stride // 2
    for i, cam in enumerate(cameras):
        pose = pose_to_matrix(cam.pose.position, cam.pose.orientation_xyzw)
        xyz = backproject(cam.depth, cam.intrinsics, pose)[off::stride, off::stride]
        d = cam.depth[off::stride, off::stride]
        rgb = cam.rgb[off::stride, off::stride]
        keep = np.isfinite(d) & (d > 0) & (d < far * FAR_FRACTION)
        if bounds is not None:
            lo, hi = np.asarray(bounds[:3]), np.asarray(bounds[3:])
            keep &= np.all((xyz >= lo) & (xyz <= hi), axis=-1)
        points.append(xyz[keep].astype(np.float32))
        colors.append(rgb[keep])
        index.append(np.full(int(keep.sum()), i))
    if not points:
        return FusedCloud(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8),
                          np.zeros(0, int))
    return FusedCloud(np.concatenate(points), np.concatenate(colors).astype(np.uint8),
                      np.concatenate(index))
