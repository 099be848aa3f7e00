"""Shared tiny configs and synthetic samples for the policy tests (2 CPU threads)."""

from __future__ import annotations

import pytest
import torch

from bi3d.policy.config import (
    DenoiserConfig,
    DiffusionConfig,
    LanguageConfig,
    PolicyConfig,
    TrainingConfig,
    VisionConfig,
)
from bi3d.policy.peract_config import (
    InputConfig,
    PerActConfig,
    PerceiverConfig,
    VoxelConfig,
    peract_training,
)
from bi3d.policy.synthetic import make_samples

# One thread: two OpenMP threads stall badly on tiny ops when the 2 cores are shared.
torch.set_num_threads(1)

TINY_CAMERAS = ("front", "left_shoulder", "right_shoulder")


def tiny_config(**diffusion) -> PolicyConfig:
    return PolicyConfig(
        vision=VisionConfig(
            cameras=TINY_CAMERAS, image_size=64, backbone_channels=32, context_tokens=96
        ),
        language=LanguageConfig(backend="hash"),
        denoiser=DenoiserConfig(width=60, heads=2, layers=2, context_layers=1),
        diffusion=DiffusionConfig(**diffusion),
        training=TrainingConfig(batch_size=4, lr=1e-3, log_every=5, checkpoint_every=1000),
    )


def train_save_load(cfg: PolicyConfig, samples, path, iterations: int = 3):
    """Train ``cfg`` for a few iterations, save to ``path``, load it back, predict once:
    (trained policy, loaded policy, the loaded policy's keypose for the first sample)."""
    import dataclasses

    from bi3d.policy.policy import Bi3DPolicy
    from bi3d.policy.train import train

    cfg = dataclasses.replace(cfg, training=dataclasses.replace(cfg.training,
                                                                iterations=iterations))
    policy = Bi3DPolicy(cfg)
    train(policy, samples, progress=False)
    loaded = Bi3DPolicy.load(policy.save(path))
    return policy, loaded, loaded.predict(samples[0][0])


@pytest.fixture(scope="session")
def tiny_samples():
    return make_samples(4, seed=0, image_size=64, cameras=TINY_CAMERAS)


PERACT_CAMERAS = ("front", "left_shoulder", "right_shoulder")
PERACT_IMAGE_SIZE = 32


def tiny_peract(num_arms: int = 2, **training) -> PerActConfig:
    """20³ grid (5 cm voxels), 4³ tokens, 16 latents: milliseconds per step."""
    tr = dict(batch_size=4, lr=2e-3, warmup_iterations=0, se3_translation=(0.0, 0.0, 0.0),
              se3_yaw_deg=0.0, log_every=10, checkpoint_every=1000)
    tr.update(training)
    return PerActConfig(
        num_arms=num_arms,
        vision=InputConfig(cameras=PERACT_CAMERAS, image_size=PERACT_IMAGE_SIZE),
        language=LanguageConfig(backend="hash"),
        voxel=VoxelConfig(grid_size=20, patch_size=5),
        perceiver=PerceiverConfig(voxel_channels=8, num_latents=16, latent_dim=32, layers=1,
                                  cross_dim_head=16, latent_heads=2, latent_dim_head=16,
                                  final_dim=8, input_dropout=0.0, attn_dropout=0.0),
        training=peract_training(**tr),
    )


@pytest.fixture(scope="module")
def peract_samples():
    return make_samples(4, seed=0, image_size=PERACT_IMAGE_SIZE, cameras=PERACT_CAMERAS)
