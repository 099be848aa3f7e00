"""The model can memorise a handful of geometrically consistent demos: every keypose comes
back within 1 cm and 5 degrees, gripper state right (tiny model, < 60 s on 2 cores)."""

import numpy as np
import pytest
import torch

from bi3d.geometry import quaternion_angle
from bi3d.policy.policy import Bi3DPolicy
from bi3d.policy.train import train

from .conftest import tiny_config


@pytest.mark.slow  # ~22 s on 2 cores: hundreds of training iterations
def test_overfits_a_handful_of_demos(tiny_samples):
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one thread is faster than two on a shared 2-core box
    try:
        cfg = tiny_config(prediction="sample", sampler="ddim", sampler_steps=10)
        tc = cfg.training
        tc.batch_size, tc.lr, tc.lr_schedule, tc.augment_prob = 8, 2e-3, "cosine", 0.0
        tc.bound_margin, tc.log_every = 0.02, 50
        policy = Bi3DPolicy(cfg, seed=0)
        history = train(policy, tiny_samples, iterations=350, progress=False)
        assert history["loss"][-1] < history["loss"][0] / 10
        preds = policy.predict_batch([obs for obs, _ in tiny_samples])
    finally:
        torch.set_num_threads(threads)
    for pred, (_, target) in zip(preds, tiny_samples, strict=True):
        for arm in range(2):
            err = np.linalg.norm(pred.poses[arm].position - target.poses[arm].position)
            ang = np.degrees(
                quaternion_angle(
                    pred.poses[arm].orientation_xyzw, target.poses[arm].orientation_xyzw
                )
            )
            assert err < 0.01, f"position error {err * 100:.2f} cm"
            assert ang < 5.0, f"rotation error {ang:.2f} deg"
            assert pred.gripper_open[arm] == target.gripper_open[arm]
