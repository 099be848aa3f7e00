"""Keypose heatmap (training.heatmap_loss_weight): an auxiliary cross-entropy that makes
each arm score the context tokens by their distance to its target keypose."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from bi3d.policy.config import ConfigError, TrainingConfig
from bi3d.policy.model import keypose_heatmap_loss
from bi3d.policy.policy import Bi3DPolicy
from bi3d.policy.train_args import config_from_args, parse_args

from .conftest import tiny_config, tiny_peract, train_save_load

POINTS = torch.tensor([[[0.5, 0.0, 0.8], [0.5, 0.3, 0.8], [0.0, 0.0, 0.0]]])  # (1, 3, 3)
VALID = torch.tensor([[True, True, False]])  # the last is padding, at the origin
TARGET = torch.tensor([[[0.5, 0.02, 0.8], [0.01, 0.0, 0.01]]])  # (1, A=2, 3)


def _logits(scores: list[list[float]]) -> torch.Tensor:
    """scores[arm][token] -> (1, P, A)."""
    return torch.tensor(scores, dtype=torch.float32).T[None]


def _policy_and_batch(cfg, samples) -> tuple[Bi3DPolicy, dict]:
    """A fresh policy of ``cfg`` (seeded) with its stats fitted on ``samples``, and the batch
    of all of them."""
    torch.manual_seed(0)
    policy = Bi3DPolicy(cfg)
    policy.fit_stats(samples)
    ds = policy.make_dataset(samples)
    return policy, policy.collate([ds[i] for i in range(len(ds))])


def test_the_loss_is_least_when_each_arm_scores_its_nearest_valid_token_highest():
    near = keypose_heatmap_loss(_logits([[9, 0, 0], [9, 0, 0]]), POINTS, VALID, TARGET, 0.05)
    far = keypose_heatmap_loss(_logits([[0, 9, 0], [0, 9, 0]]), POINTS, VALID, TARGET, 0.05)
    assert float(near) < 0.01 < float(far)
    # The second arm's target sits on the padding token, at the origin: padding takes no
    # weight and its score counts for nothing, so the nearest valid token (the first) is
    # the one to score.
    padding = keypose_heatmap_loss(_logits([[9, 0, 0], [9, 0, 50]]), POINTS, VALID, TARGET,
                                   0.05)
    assert torch.isfinite(padding) and float(padding) == pytest.approx(float(near), abs=1e-4)


def _with_heatmap(weight: float = 1.0):
    cfg = tiny_config()
    return dataclasses.replace(cfg, training=dataclasses.replace(
        cfg.training, heatmap_loss_weight=weight))


def test_training_adds_the_heatmap_loss_and_its_gradient_reaches_the_context(tiny_samples):
    policy, batch = _policy_and_batch(_with_heatmap(), tiny_samples)
    losses = policy.model(batch)
    assert float(losses["heatmap"].detach()) > 0
    losses["heatmap"].backward()
    head = policy.model.heatmap_head.weight.grad
    encoder = next(policy.model.encoder.proj.parameters()).grad
    assert head is not None and head.abs().sum() > 0
    assert encoder is not None and encoder.abs().sum() > 0  # the scene tokens learn too
    plain = Bi3DPolicy(tiny_config())
    assert plain.model.heatmap_head is None  # off by default: old checkpoints load as before


def test_a_heatmap_checkpoint_saves_loads_and_predicts(tiny_samples, tmp_path):
    trained, loaded, keypose = train_save_load(_with_heatmap(), tiny_samples,
                                               tmp_path / "h.pt")
    assert loaded.cfg.training.heatmap_loss_weight == 1.0
    assert torch.equal(trained.model.heatmap_head.weight, loaded.model.heatmap_head.weight)
    assert len(keypose.poses) == 2


def test_the_weight_is_validated_and_reaches_bi3d_only():
    with pytest.raises(ConfigError, match="heatmap_loss_weight"):
        TrainingConfig(heatmap_loss_weight=-1)
    with pytest.raises(ConfigError, match="heatmap_sigma"):
        TrainingConfig(heatmap_sigma=0)
    with pytest.raises(ConfigError, match="PerAct's translation head"):
        tiny_peract(heatmap_loss_weight=1.0)
    cfg = config_from_args(parse_args(["--synthetic", "1", "--out", "x", "--heatmap-loss", "2",
                                    "--heatmap-sigma", "0.02"]))
    assert (cfg.training.heatmap_loss_weight, cfg.training.heatmap_sigma) == (2.0, 0.02)
    with pytest.raises(SystemExit, match="--heatmap-loss apply to --policy bi3d only"):
        config_from_args(parse_args(["--synthetic", "1", "--out", "x", "--policy", "peract2",
                                  "--heatmap-loss", "2"]))


def test_the_anchor_is_each_arms_soft_argmax_over_the_valid_tokens():
    from bi3d.policy.model import heatmap_anchor

    anchor = heatmap_anchor(_logits([[50, 0, 0], [0, 0, 0]]), POINTS, VALID)
    torch.testing.assert_close(anchor[0, 0], POINTS[0, 0])
    torch.testing.assert_close(anchor[0, 1], POINTS[0, :2].mean(0))  # padding excluded


def test_an_anchor_radius_anchors_on_the_likelier_of_two_objects():
    """A heatmap split 60/40 between two objects 0.3 m apart: the plain soft-argmax lands
    between them, the radius-limited one on the likelier."""
    from bi3d.policy.model import heatmap_anchor

    # (1, P=3, A=2): arm 0 favours token 0, arm 1 token 1; token 2 is padding.
    logits = torch.log(torch.tensor([[0.6, 0.4], [0.4, 0.6], [1e-6, 1e-6]]))[None]
    plain = heatmap_anchor(logits, POINTS, VALID)
    near = heatmap_anchor(logits, POINTS, VALID, radius=0.05)
    assert 0.05 < float(plain[0, 0, 1]) < 0.25  # between the two, 0.3 m apart in y
    torch.testing.assert_close(near[0, 0], POINTS[0, 0])
    torch.testing.assert_close(near[0, 1], POINTS[0, 1])  # the second arm's likelier one
    args = parse_args(["--synthetic", "1", "--out", "x", "--heatmap-loss", "1",
                       "--heatmap-anchors", "--heatmap-anchor-radius", "0.05"])
    assert config_from_args(args).denoiser.heatmap_anchor_radius == 0.05
    cfg = _with_anchors()
    with pytest.raises(ConfigError, match=r"heatmap_anchor_radius=-0\.1"):
        dataclasses.replace(cfg.denoiser, heatmap_anchor_radius=-0.1)
    with pytest.raises(ConfigError, match=r"anchor: set denoiser\.heatmap_anchors"):
        dataclasses.replace(cfg.denoiser, heatmap_anchors=False, heatmap_anchor_radius=0.05)


def _with_anchors():
    cfg = _with_heatmap()
    return dataclasses.replace(cfg, denoiser=dataclasses.replace(cfg.denoiser,
                                                                 heatmap_anchors=True))


def test_anchor_tokens_join_the_context_where_the_heatmap_points(tiny_samples, tmp_path):
    policy, batch = _policy_and_batch(_with_anchors(), tiny_samples)
    model = policy.model.eval()
    with torch.no_grad():
        ctx = model.encode(batch)
        points = ctx.scene_points.shape[1]
        assert ctx.scene_mask.shape[1] == points + 2 * 2  # proprioception + anchors
        keys = ctx.layer_kv[0][0][0]
        model.heatmap_head.bias.copy_(torch.tensor([50.0, -50.0]))  # another heatmap
        model.heatmap_head.weight.mul_(20)
        moved = model.encode(batch).layer_kv[0][0][0]
    assert torch.equal(keys[:, :, :points + 2], moved[:, :, :points + 2])  # scene, hands
    assert not torch.allclose(keys[:, :, points + 2:], moved[:, :, points + 2:])  # anchors
    _, loaded, keypose = train_save_load(_with_anchors(), tiny_samples, tmp_path / "a.pt")
    assert loaded.cfg.denoiser.heatmap_anchors and len(keypose.poses) == 2


def test_anchors_need_the_heatmap_loss():
    cfg = tiny_config()
    with pytest.raises(ConfigError, match="heatmap_anchors needs the heatmap"):
        dataclasses.replace(cfg, denoiser=dataclasses.replace(cfg.denoiser,
                                                              heatmap_anchors=True))
    args = parse_args(["--synthetic", "1", "--out", "x", "--heatmap-loss", "1",
                   "--heatmap-anchors"])
    assert config_from_args(args).denoiser.heatmap_anchors


def test_loading_a_heatmap_checkpoint_into_a_plain_model_names_the_difference(
        tiny_samples, tmp_path):
    from bi3d.policy.interface import CheckpointError

    train_save_load(_with_heatmap(), tiny_samples, tmp_path / "h.pt",
                    iterations=1)
    with pytest.raises(CheckpointError, match="heatmap_head"):
        Bi3DPolicy(tiny_config()).load_weights(tmp_path / "h.pt")


def test_teacher_forced_anchors_replace_the_heatmaps_in_their_rows_only(tiny_samples):
    policy, batch = _policy_and_batch(_with_anchors(), tiny_samples)
    model = policy.model.eval()
    B = batch["target_pos"].shape[0]
    assert B >= 2
    rows = torch.zeros(B, dtype=torch.bool)
    rows[0] = True
    with torch.no_grad():
        ctx = model.encode(batch)
        forced = model.encode(batch, (batch["target_pos"] + 0.1, rows))
    points = ctx.scene_points.shape[1]
    keys, forced_keys = ctx.layer_kv[0][0][0], forced.layer_kv[0][0][0]  # (B, heads, S, d)
    assert torch.equal(keys[:, :, :points + 2], forced_keys[:, :, :points + 2])
    assert not torch.allclose(keys[0, :, points + 2:], forced_keys[0, :, points + 2:])
    assert torch.equal(keys[1:], forced_keys[1:])  # rows not forced keep the heatmap's


def test_teacher_forcing_is_configured_validated_and_trains(tiny_samples):
    args = parse_args(["--synthetic", "1", "--out", "x", "--heatmap-loss", "1",
                       "--heatmap-anchors", "--anchor-teacher-forcing", "0.5",
                       "--anchor-teacher-noise", "0.02"])
    training = config_from_args(args).training
    assert (training.anchor_teacher_forcing, training.anchor_teacher_noise) == (0.5, 0.02)
    with pytest.raises(ConfigError, match=r"anchor_teacher_forcing=1\.5"):
        dataclasses.replace(training, anchor_teacher_forcing=1.5)
    cfg = _with_heatmap()
    with pytest.raises(ConfigError, match=r"set denoiser\.heatmap_anchors too"):
        dataclasses.replace(cfg, training=dataclasses.replace(cfg.training,
                                                              anchor_teacher_forcing=0.5))
    cfg = _with_anchors()
    forced = dataclasses.replace(cfg, training=dataclasses.replace(
        cfg.training, anchor_teacher_forcing=1.0))
    policy, batch = _policy_and_batch(forced, tiny_samples)
    losses = policy.model.train()(batch)
    losses["loss"].backward()
    assert policy.model.anchor_embed[0].weight.grad.abs().sum() > 0
    # In eval mode (a validation loss) the anchors are the heatmap's, whatever the setting.
    model, encode, forced_args = policy.model, policy.model.encode, []

    def recording_encode(batch, forced_anchor=None):
        forced_args.append(forced_anchor)
        return encode(batch, forced_anchor)

    model.encode = recording_encode
    with torch.no_grad():
        model.train()(batch)
        model.eval()(batch)
    assert forced_args[0] is not None and bool(forced_args[0][1].all())  # F = 1: every row
    assert forced_args[1] is None


def test_an_anchor_residual_keypose_is_its_anchor_plus_the_heads_offset(tiny_samples):
    cfg = _with_anchors()
    residual = dataclasses.replace(
        cfg, denoiser=dataclasses.replace(cfg.denoiser, anchor_residual=True),
        diffusion=dataclasses.replace(cfg.diffusion, prediction="sample"))
    policy, batch = _policy_and_batch(residual, tiny_samples)
    model = policy.model.eval()
    with torch.no_grad():
        model.pos_head.weight.zero_()
        model.pos_head.bias.zero_()
        ctx = model.encode(batch)
        B = batch["target_pos"].shape[0]
        pos, *_ = model.denoise(ctx, torch.randn(B, 2, 3), torch.randn(B, 2, 6),
                                torch.zeros(B))
        torch.testing.assert_close(model.denormalize_pos(pos), ctx.anchor_pos)
        sampled = model.sample(batch, candidates=2)["pos"]  # clipped to the workspace
    assert sampled.shape == (B, 2, 3)
    losses = policy.model.train()(batch)
    assert torch.isfinite(losses["loss"])
    args = parse_args(["--synthetic", "1", "--out", "x", "--heatmap-loss", "1",
                       "--heatmap-anchors", "--anchor-residual", "--prediction", "sample"])
    assert config_from_args(args).denoiser.anchor_residual
    with pytest.raises(ConfigError, match="anchor_residual offsets"):
        dataclasses.replace(residual, diffusion=cfg.diffusion)  # epsilon prediction


def test_an_anchored_policy_refuses_an_observation_with_no_scene_point(tiny_samples):
    """With no valid token the heatmap's anchor is NaN and, with the residual, so is the
    keypose: the policy raises (the node reports INFERENCE_FAILED) instead of answering it."""
    from bi3d.policy.torch_policy import NonFiniteKeyposeError

    cfg = _with_anchors()
    cfg = dataclasses.replace(
        cfg, denoiser=dataclasses.replace(cfg.denoiser, anchor_residual=True),
        diffusion=dataclasses.replace(cfg.diffusion, prediction="sample"))
    policy = Bi3DPolicy(cfg)
    policy.fit_stats(tiny_samples)
    obs = tiny_samples[0][0]
    assert all(np.isfinite(p.position).all() for p in policy.predict(obs).poses)
    blind = dataclasses.replace(obs, cameras=[
        dataclasses.replace(c, depth=np.zeros_like(c.depth)) for c in obs.cameras])
    with pytest.raises(NonFiniteKeyposeError, match=r"non-finite keypose .* step 0 .*scene bounds"):
        policy.predict(blind)
