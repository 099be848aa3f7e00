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


@pytest.fixture(scope="session")
def tiny_samples():
    return make_samples(4, seed=0, image_size=64, cameras=TINY_CAMERAS)
