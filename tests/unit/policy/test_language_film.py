"""Language FiLM (vision.language_film): the instruction modulates every small_cnn stage,
or a frozen backbone's projection of its cached features to tokens.

It starts as the unconditioned network (zero-initialised generators), learns (gradients
reach the generators), makes the pixel features depend on the instruction, survives a
checkpoint round trip, and leaves a frozen backbone's feature cache instruction-free."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from bi3d.policy.config import PolicyConfig
from bi3d.policy.policy import Bi3DPolicy
from bi3d.policy.train import main as train_main
from bi3d.policy.vision import FiLMProjection, SmallCNN

from .conftest import tiny_config, train_save_load

E = 16  # conditioning width of the backbone-level tests


def _with_film():
    cfg = tiny_config()
    return dataclasses.replace(cfg, vision=dataclasses.replace(cfg.vision, language_film=True))


def _frozen_with_film():
    cfg = _with_film()
    return dataclasses.replace(cfg, vision=dataclasses.replace(cfg.vision,
                                                               backbone="mobilenet_v2"))


def test_film_projection_starts_unconditioned_then_depends_on_the_condition():
    torch.manual_seed(0)
    proj = FiLMProjection(8, 16, E)
    plain = torch.nn.Sequential(proj.inp, proj.out)  # the projection without its FiLM
    feats = torch.randn(2, 3, 4, 4, 8)  # (B, N, h, w, C)
    a, b = torch.randn(2, E), torch.randn(2, E)
    assert proj(feats, a).shape == (2, 3, 4, 4, 16)
    torch.testing.assert_close(proj(feats, a), plain(feats))
    torch.nn.init.normal_(proj.film.weight, std=0.1)  # as after some training
    assert not torch.allclose(proj(feats, a), proj(feats, b))
    # Each sample is modulated by its own condition only.
    torch.testing.assert_close(proj(feats[:1], a[:1]), proj(feats, a)[:1])


def test_a_frozen_backbone_is_filmed_after_its_cache(tiny_samples):
    """The cached features stay the instruction's-free backbone output; the FiLM sits in
    the projection, and gradients reach its generator."""
    torch.manual_seed(0)
    policy = Bi3DPolicy(_frozen_with_film())
    encoder = policy.model.encoder
    assert not hasattr(encoder.backbone, "film")  # the frozen trunk itself is not filmed
    assert isinstance(encoder.proj, FiLMProjection)
    policy.fit_stats(tiny_samples)
    ds = policy.make_dataset(tiny_samples)
    batch = policy.collate([ds[i] for i in range(len(ds))])
    policy.model.train()
    policy.model.forward(batch)["loss"].backward()
    assert encoder.proj.film.weight.grad.abs().sum() > 0
    assert len(encoder._feature_cache) == len(ds)


def test_film_starts_as_the_unconditioned_network_then_depends_on_the_condition():
    torch.manual_seed(0)
    plain, filmed = SmallCNN(16), SmallCNN(16, film_dim=E)
    filmed.net.load_state_dict(plain.net.state_dict())
    rgb = torch.rand(2, 3, 32, 32)
    a, b = torch.randn(2, E), torch.randn(2, E)
    assert torch.allclose(filmed(rgb, a), plain(rgb), atol=1e-6)
    for gen in filmed.film:  # as after some training
        torch.nn.init.normal_(gen.weight, std=0.1)
    assert not torch.allclose(filmed(rgb, a), filmed(rgb, b))
    with pytest.raises(ValueError, match="conditioning"):
        filmed(rgb)


def test_gradients_reach_the_film_generators(tiny_samples):
    torch.manual_seed(0)
    policy = Bi3DPolicy(_with_film())
    policy.fit_stats(tiny_samples)
    ds = policy.make_dataset(tiny_samples)
    batch = policy.collate([ds[i] for i in range(len(ds))])
    policy.model.train()
    policy.model.forward(batch)["loss"].backward()
    for gen in policy.model.encoder.backbone.film:
        assert gen.weight.grad is not None and gen.weight.grad.abs().sum() > 0


def test_without_film_the_backbone_has_no_generators_and_old_configs_load():
    assert Bi3DPolicy(tiny_config()).model.encoder.backbone.film is None
    data = tiny_config().to_dict()
    del data["vision"]["language_film"]  # a checkpoint from before the option
    assert PolicyConfig.from_dict(data).vision.language_film is False


def test_a_filmed_policy_trains_saves_loads_and_predicts(tiny_samples, tmp_path):
    policy, loaded, kp = train_save_load(_with_film(), tiny_samples, tmp_path / "film.pt")
    assert loaded.cfg.vision.language_film
    for gen, trained in zip(loaded.model.encoder.backbone.film,
                            policy.model.encoder.backbone.film, strict=True):
        assert torch.equal(gen.weight, trained.weight)
    assert torch.isfinite(torch.as_tensor(kp.poses[1].position)).all()


def test_a_filmed_frozen_policy_trains_saves_loads_and_predicts(tiny_samples, tmp_path):
    policy, loaded, kp = train_save_load(_frozen_with_film(), tiny_samples, tmp_path / "f.pt")
    assert loaded.cfg.vision.language_film and loaded.cfg.vision.backbone == "mobilenet_v2"
    assert torch.equal(loaded.model.encoder.proj.film.weight,
                       policy.model.encoder.proj.film.weight)
    assert torch.isfinite(torch.as_tensor(kp.poses[1].position)).all()


def test_the_flag_belongs_to_bi3d_only(tmp_path):
    with pytest.raises(SystemExit, match="--language-film apply to --policy bi3d only"):
        train_main(["--policy", "peract2", "--synthetic", "2", "--out", str(tmp_path),
                    "--language-film"])
