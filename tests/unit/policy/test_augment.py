"""SE(3) augmentation: the scene, the proprioception and the targets move as one rigid body."""

from __future__ import annotations

import math

import pytest
import torch

from bi3d.policy.augment import SE3Range, apply_motions, sample_motions, widened_bounds
from bi3d.policy.config import ConfigError, TrainingConfig
from bi3d.policy.pointcloud import backproject_depth
from bi3d.policy.rotation import rotation_6d_to_matrix

PERACT = SE3Range((0.125, 0.125, 0.125), math.radians(45.0), (0.475, 0.0))


def _batch(b: int = 4, a: int = 2, n: int = 2) -> dict:
    g = torch.Generator().manual_seed(0)
    cam = torch.eye(4).repeat(b, n, 1, 1)
    cam[..., :3, 3] = torch.rand(b, n, 3, generator=g) + torch.tensor([0.0, 0.0, 1.0])
    rot = torch.linalg.qr(torch.randn(b, a, 3, 3, generator=g)).Q
    rot = rot * torch.det(rot)[..., None, None].sign()
    six = torch.cat([rot[..., :, 0], rot[..., :, 1]], dim=-1)
    return {"cam_to_world": cam, "intrinsics": torch.tensor([[100.0, 0, 8], [0, 100.0, 8],
                                                             [0, 0, 1]]).repeat(b, n, 1, 1),
            "depth": 0.5 + torch.rand(b, n, 16, 16, generator=g),
            "proprio_pos": torch.rand(b, a, 3, generator=g), "proprio_rot": six.clone(),
            "target_pos": torch.rand(b, a, 3, generator=g), "target_rot": six.clone(),
            "target_open": torch.ones(b, a)}


def test_points_keyposes_and_proprio_keep_their_relative_geometry():
    batch = _batch()
    motion = sample_motions(4, PERACT, torch.Generator().manual_seed(1))
    moved = apply_motions(batch, motion)
    for key in ("target_open", "depth", "intrinsics"):
        assert moved[key] is batch[key]
    # (B, N, 3, H, W) -> (B, N*H*W, 3)
    pts = backproject_depth(batch["depth"], batch["intrinsics"], batch["cam_to_world"])
    pts = pts.permute(0, 1, 3, 4, 2).reshape(4, -1, 3)
    pts2 = backproject_depth(moved["depth"], moved["intrinsics"], moved["cam_to_world"])
    pts2 = pts2.permute(0, 1, 3, 4, 2).reshape(4, -1, 3)
    # Every scene point, target and proprio position moved by the same rigid motion: the
    # target's offset from each point, in the target's own frame, is unchanged.
    for b in range(4):
        r_t = rotation_6d_to_matrix(batch["target_rot"][b, 0])
        r_t2 = rotation_6d_to_matrix(moved["target_rot"][b, 0])
        before = r_t.T @ (pts[b] - batch["target_pos"][b, 0]).T
        after = r_t2.T @ (pts2[b] - moved["target_pos"][b, 0]).T
        assert torch.allclose(before, after, atol=1e-4)
        gap = batch["proprio_pos"][b] - batch["target_pos"][b]
        gap2 = moved["proprio_pos"][b] - moved["target_pos"][b]
        assert torch.allclose(gap.norm(dim=-1), gap2.norm(dim=-1), atol=1e-5)


def test_motions_stay_in_range_and_keep_gravity():
    motion = sample_motions(500, PERACT, torch.Generator().manual_seed(2))
    rot = motion[:, :3, :3]
    assert torch.allclose(rot[:, 2], torch.tensor([0.0, 0.0, 1.0]).expand(500, 3))
    yaw = torch.atan2(rot[:, 1, 0], rot[:, 0, 0])
    assert yaw.abs().max() <= math.radians(45.0) + 1e-6 and yaw.abs().max() > math.radians(40)
    center = torch.tensor([0.475, 0.0, 0.0])
    shift = motion[:, :3, 3] - (center - rot @ center)  # the translation part
    assert shift.abs().max() <= 0.125 + 1e-6 and shift.abs().max() > 0.11


def test_widened_bounds_hold_every_augmented_target():
    batch = _batch(b=64)
    lo = batch["target_pos"].min(0).values
    hi = batch["target_pos"].max(0).values
    bounds = widened_bounds(torch.stack([lo, hi], dim=1), PERACT)
    for seed in range(5):
        moved = apply_motions(batch, sample_motions(64, PERACT,
                                                    torch.Generator().manual_seed(seed)))
        pos = moved["target_pos"]
        assert bool((pos >= bounds[:, 0] - 1e-5).all() and (pos <= bounds[:, 1] + 1e-5).all())
    off = SE3Range((0.0, 0.0, 0.0), 0.0, (0.475, 0.0))
    same = torch.stack([lo, hi], dim=1)
    assert widened_bounds(same, off) is same


def test_config_validates_the_range():
    tc = TrainingConfig(se3_translation=(0.125, 0.125, 0.125), se3_yaw_deg=45.0)
    assert tc.se3_range.enabled and tc.se3_range.yaw == pytest.approx(math.radians(45.0))
    assert not TrainingConfig().se3_range.enabled
    with pytest.raises(ConfigError, match="se3_yaw_deg"):
        TrainingConfig(se3_yaw_deg=200.0)
    with pytest.raises(ConfigError, match="se3_translation"):
        TrainingConfig(se3_translation=(0.1, -0.1, 0.0))
