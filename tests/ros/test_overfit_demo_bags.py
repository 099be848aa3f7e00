"""The policy overfits a handful of recorded demo bags and reproduces their keyposes
within 1 cm and 5 degrees: the whole data path (expert -> bag -> samples -> training)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bi3d.data.demos import load_demo_samples
from bi3d.geometry import quaternion_angle
from bi3d.policy.config import (
    DenoiserConfig,
    DiffusionConfig,
    LanguageConfig,
    PolicyConfig,
    TrainingConfig,
    VisionConfig,
)
from bi3d.policy.policy import Bi3DPolicy
from bi3d.policy.train import train
from bi3d_ros.tools.generate_demos import DemoJob, record_demo


@pytest.mark.slow  # ~60 s on 2 cores: expert demos, bags, then training to overfit
def test_overfits_recorded_demo_bags(tmp_path):
    for seed in (0, 1):
        assert record_demo(DemoJob("lift_ball", 0, seed, 64, str(tmp_path))).success
    samples, per_task = load_demo_samples([tmp_path])
    assert per_task == {"lift_ball": 2} and len(samples) >= 6
    cfg = PolicyConfig(
        vision=VisionConfig(cameras=("front", "left_shoulder", "right_shoulder"), image_size=64,
                            backbone_channels=32, context_tokens=96),
        language=LanguageConfig(backend="hash"),
        denoiser=DenoiserConfig(width=60, heads=2, layers=2, context_layers=1),
        diffusion=DiffusionConfig(prediction="sample", sampler="ddim", sampler_steps=10),
        training=TrainingConfig(batch_size=8, lr=2e-3, lr_schedule="cosine", augment_prob=0.0,
                                bound_margin=0.02, log_every=50, checkpoint_every=10**6),
    )
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        policy = Bi3DPolicy(cfg, seed=0)
        train(policy, samples, iterations=1000, progress=False)
        preds = policy.predict_batch([obs for obs, _ in samples])
    finally:
        torch.set_num_threads(threads)
    for pred, (_, target) in zip(preds, samples, strict=True):
        for arm in range(2):
            err = np.linalg.norm(pred.poses[arm].position - target.poses[arm].position)
            ang = np.degrees(quaternion_angle(pred.poses[arm].orientation_xyzw,
                                              target.poses[arm].orientation_xyzw))
            assert err < 0.01, f"step {target.step} arm {arm}: position error {err * 100:.2f} cm"
            assert ang < 5.0, f"step {target.step} arm {arm}: rotation error {ang:.2f} deg"
            assert pred.gripper_open[arm] == target.gripper_open[arm]
