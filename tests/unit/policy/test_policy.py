import dataclasses

import numpy as np
import pytest
import torch

from bi3d.policy.batching import ObservationError
from bi3d.policy.interface import CheckpointError, Policy
from bi3d.policy.model import StatsMissingError
from bi3d.policy.policy import Bi3DPolicy

from .conftest import tiny_config


def test_predict_returns_a_valid_bimanual_keypose(tiny_samples):
    policy = Bi3DPolicy(tiny_config())
    assert isinstance(policy, Policy)
    policy.fit_stats(tiny_samples)
    obs = tiny_samples[0][0]
    out = policy.predict(obs)
    assert out.policy_name == policy.name and out.episode_id == obs.episode_id
    for pose in out.poses:
        assert pose.position.shape == (3,) and np.isfinite(pose.position).all()
        assert np.linalg.norm(pose.orientation_xyzw) == pytest.approx(1.0)
    assert all(isinstance(g, bool) for g in out.gripper_open + out.ignore_collision)


def test_reset_makes_predictions_reproducible(tiny_samples):
    policy = Bi3DPolicy(tiny_config(sampler="ddpm", train_timesteps=20, sampler_steps=5))
    policy.fit_stats(tiny_samples)
    obs = tiny_samples[1][0]
    a = policy.predict(obs).poses[0].position
    b = policy.predict(obs).poses[0].position
    policy.reset()
    c = policy.predict(obs).poses[0].position
    assert not np.allclose(a, b)  # DDPM draws fresh noise...
    np.testing.assert_allclose(a, c)  # ...from the same seed after reset()


def test_single_arm_mode_holds_the_other_arm(tiny_samples):
    cfg = dataclasses.replace(tiny_config(), num_arms=1, single_arm="right")
    policy = Bi3DPolicy(cfg)
    assert tuple(policy.fit_stats(tiny_samples).shape) == (1, 2, 3)
    obs = tiny_samples[0][0]
    out = policy.predict(obs)
    np.testing.assert_allclose(out.poses[0].position, obs.ee_poses[0].position)
    assert out.gripper_open[0] == obs.gripper_open[0]
    assert not np.allclose(out.poses[1].position, obs.ee_poses[1].position)


def test_loss_keys_and_backward(tiny_samples):
    policy = Bi3DPolicy(tiny_config())
    ds = policy.make_dataset(tiny_samples)
    policy.fit_stats(ds)
    batch = policy.collate([ds[0], ds[1]])
    batch["augment_scales"] = [0.8, 1.2]
    losses = policy.compute_loss(batch)
    assert set(losses) == {"loss", "position", "rotation", "open", "ignore_collision"}
    losses["loss"].backward()
    grads = [p.grad for p in policy.model.encoder.backbone.parameters()]
    assert all(g is not None for g in grads)


def test_missing_stats_are_reported(tiny_samples, tmp_path):
    policy = Bi3DPolicy(tiny_config())
    with pytest.raises(StatsMissingError, match="fit_stats"):
        policy.predict(tiny_samples[0][0])
    path = policy.save(tmp_path / "nostats.pt")
    with pytest.raises(CheckpointError, match="no normalisation stats"):
        Bi3DPolicy.load(path)
    state = torch.load(path, weights_only=True)
    del state["state_dict"]["pos_bounds"]
    torch.save(state, path)
    with pytest.raises(CheckpointError, match="no normalisation stats"):
        Bi3DPolicy.load(path)


def test_checkpoint_round_trip_and_config_mismatch(tiny_samples, tmp_path):
    policy = Bi3DPolicy(tiny_config(), seed=3)
    policy.fit_stats(tiny_samples)
    path = policy.save(tmp_path / "ckpt.pt", extra={"iteration": 7})
    loaded = Bi3DPolicy.load(path)
    for k, v in policy.model.state_dict().items():
        torch.testing.assert_close(loaded.model.state_dict()[k], v)
    obs = tiny_samples[2][0]
    policy.reset()
    loaded.seed = policy.seed
    loaded.reset()
    np.testing.assert_allclose(
        policy.predict(obs).poses[1].position, loaded.predict(obs).poses[1].position, atol=1e-6
    )
    other = tiny_config()
    other.denoiser.layers = 3
    with pytest.raises(CheckpointError, match=r"denoiser\.layers: checkpoint 2 != current 3"):
        Bi3DPolicy(other).load_weights(path)
    with pytest.raises(CheckpointError, match="does not exist"):
        Bi3DPolicy.load(tmp_path / "nope.pt")


def test_bad_observations_are_rejected(tiny_samples):
    policy = Bi3DPolicy(tiny_config())
    policy.fit_stats(tiny_samples)
    obs = dataclasses.replace(tiny_samples[0][0])
    obs.cameras = obs.cameras[:2]
    with pytest.raises(ObservationError, match="lacks cameras"):
        policy.predict(obs)
    obs = dataclasses.replace(tiny_samples[0][0])
    cam = dataclasses.replace(obs.cameras[0], depth=obs.cameras[0].depth.copy())
    cam.depth[3, 3] = np.nan
    obs.cameras = [cam, *obs.cameras[1:]]
    with pytest.raises(ObservationError, match="NaN"):
        policy.predict(obs)


def test_observations_of_another_size_are_resized(tiny_samples):
    from bi3d.policy.batching import observation_tensors
    from bi3d.policy.synthetic import make_sample

    cfg = tiny_config()
    big, _ = make_sample(0, image_size=128, cameras=cfg.vision.cameras)
    small = tiny_samples[0][0]
    a, b = observation_tensors(big, cfg), observation_tensors(small, cfg)
    assert a["rgb"].shape == b["rgb"].shape == (3, 3, 64, 64)
    torch.testing.assert_close(a["intrinsics"], b["intrinsics"], atol=1e-3, rtol=0)
