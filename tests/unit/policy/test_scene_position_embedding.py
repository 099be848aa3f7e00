"""Scene position embedding (denoiser.scene_position_embedding): scene tokens carry where
they are, so what an arm token reads through attention depends on the tokens' positions,
not only on its attention weights; off by default, and old checkpoints load unchanged."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from bi3d.policy.config import PolicyConfig
from bi3d.policy.policy import Bi3DPolicy
from bi3d.policy.train import main as train_main

from .conftest import tiny_config, train_save_load


def _with_embedding():
    cfg = tiny_config()
    return dataclasses.replace(
        cfg, denoiser=dataclasses.replace(cfg.denoiser, scene_position_embedding=True))


def _batch(policy, samples):
    policy.fit_stats(samples)
    ds = policy.make_dataset(samples)
    return policy.collate([ds[i] for i in range(len(ds))])


def test_the_values_carry_the_points_positions(tiny_samples):
    torch.manual_seed(0)
    policy = Bi3DPolicy(_with_embedding())
    model = policy.model.eval()
    batch = _batch(policy, tiny_samples)
    with torch.no_grad():
        values = model.encode(batch).layer_kv[0][0][1]  # first layer's scene values
        last = model.point_embed[-1]
        last.weight.zero_()
        last.bias.zero_()  # the embedding now adds nothing
        blind = model.encode(batch).layer_kv[0][0][1]
    assert values.shape == blind.shape
    assert not torch.allclose(values, blind)
    # The embedding is a function of position: two points, two embeddings.
    torch.manual_seed(0)
    embed = Bi3DPolicy(_with_embedding()).model.point_embed
    pair = embed(torch.tensor([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]))
    assert not torch.allclose(pair[0], pair[1])
    assert Bi3DPolicy(tiny_config()).model.point_embed is None


def test_gradients_reach_the_embedding(tiny_samples):
    torch.manual_seed(0)
    policy = Bi3DPolicy(_with_embedding())
    batch = _batch(policy, tiny_samples)
    policy.model.train()
    policy.model.forward(batch)["loss"].backward()
    first = policy.model.point_embed[0]
    assert first.weight.grad is not None and first.weight.grad.abs().sum() > 0


def test_old_configs_load_without_it():
    data = tiny_config().to_dict()
    del data["denoiser"]["scene_position_embedding"]
    assert PolicyConfig.from_dict(data).denoiser.scene_position_embedding is False


def test_a_policy_with_it_trains_saves_loads_and_predicts(tiny_samples, tmp_path):
    policy, loaded, kp = train_save_load(_with_embedding(), tiny_samples, tmp_path / "pos.pt")
    assert loaded.cfg.denoiser.scene_position_embedding
    assert torch.equal(loaded.model.point_embed[0].weight, policy.model.point_embed[0].weight)
    assert torch.isfinite(torch.as_tensor(kp.poses[1].position)).all()


def test_the_flag_belongs_to_bi3d_only(tmp_path):
    with pytest.raises(SystemExit, match="--scene-position-embedding apply to --policy bi3d"):
        train_main(["--policy", "peract2", "--synthetic", "2", "--out", str(tmp_path),
                    "--scene-position-embedding"])
