"""Several keypose candidates per observation, answered by their medoid."""

import numpy as np
import pytest
import torch

from bi3d.policy.config import ConfigError, DiffusionConfig
from bi3d.policy.interface import CheckpointError
from bi3d.policy.loading import load_policy
from bi3d.policy.model import Context, medoid_index
from bi3d.policy.policy import Bi3DPolicy

from .conftest import tiny_config, tiny_peract


def test_medoid_is_a_sample_of_the_larger_cluster_never_the_mean_of_two():
    # Left arm: three candidates near x=0, two near x=0.5; the right arm agrees everywhere.
    pos = torch.zeros(1, 5, 2, 3)
    pos[0, :, 0, 0] = torch.tensor([0.5, 0.0, 0.51, 0.01, 0.02])
    assert medoid_index(pos).tolist() == [4]  # x=0.02: least summed distance to the rest
    # Both arms count: an outlier of the right arm moves the answer off candidate 4.
    pos[0, 4, 1, 2] = 1.0
    assert medoid_index(pos).tolist() == [3]


def test_context_repeat_each_repeats_every_field_each_observation_in_a_row():
    B, times = 2, 3
    per_obs = torch.arange(B, dtype=torch.float32)

    def tensor(*shape):  # observation b holds the value b everywhere
        return per_obs.view(B, *([1] * len(shape))).expand(B, *shape).clone()

    kv = ((tensor(4, 8), tensor(4, 8)), (tensor(5, 8), tensor(5, 8)))
    ctx = Context(layer_kv=[kv, kv], scene_mask=tensor(4).bool(), lang_mask=tensor(5).bool(),
                  cond=tensor(8), loop_tokens=tensor(6, 8), loop_pos=tensor(6, 3),
                  loop_mask=tensor(6).bool(), heatmap_logits=None,
                  scene_points=tensor(4, 3), scene_valid=tensor(4).bool(),
                  anchor_pos=tensor(2, 3))
    out = ctx.repeat_each(times)
    expected = per_obs.repeat_interleave(times)  # 0 0 0 1 1 1
    assert out.heatmap_logits is None
    for name in ("cond", "loop_tokens", "loop_pos", "scene_points", "anchor_pos"):
        value = getattr(out, name)
        assert value.shape[0] == B * times, name
        torch.testing.assert_close(value.flatten(1)[:, 0], expected)
    for name in ("scene_mask", "lang_mask", "loop_mask", "scene_valid"):
        assert getattr(out, name).flatten(1)[:, 0].tolist() == [False] * 3 + [True] * 3
    assert len(out.layer_kv) == 2
    for (sk, sv), (lk, lv) in out.layer_kv:
        for t in (sk, sv, lk, lv):
            torch.testing.assert_close(t[:, 0, 0], expected)


def test_candidates_answer_the_medoid_of_the_same_draws(tiny_samples):
    """The K candidates of each observation are the answers for K copies of it drawn from
    the same noise, and each observation gets the medoid of its own K (in metres)."""
    K = 5
    policy = Bi3DPolicy(tiny_config())
    policy.fit_stats(tiny_samples)
    model = policy.model.eval()
    ds = policy.make_dataset(tiny_samples)
    two = policy.collate([ds[1], ds[2]])  # two different observations

    def each_k_times(v):
        return (v.repeat_interleave(K, dim=0) if torch.is_tensor(v)
                else [x for x in v for _ in range(K)])

    copies = {k: each_k_times(v) for k, v in two.items()}
    each = model.sample(copies, generator=torch.Generator().manual_seed(7), candidates=1)
    best = model.sample(two, generator=torch.Generator().manual_seed(7), candidates=K)
    for b in range(2):
        positions = each["pos"][b * K:(b + 1) * K].numpy()  # (K, A, 3)
        assert np.ptp(positions, axis=0).max() > 1e-3  # the draws differ
        spread = np.linalg.norm(positions[:, None] - positions[None], axis=-1).sum(-1)
        medoid = b * K + int(spread.sum(1).argmin())
        for key in ("pos", "rot6d", "open", "ignore"):
            torch.testing.assert_close(best[key][b], each[key][medoid], rtol=1e-4, atol=1e-5)
    with pytest.raises(ValueError, match="at least 1"):
        model.sample(two, candidates=0)


def test_candidates_are_an_inference_choice_a_checkpoint_loads_with(tiny_samples, tmp_path):
    policy = Bi3DPolicy(tiny_config())
    policy.fit_stats(tiny_samples)
    path = policy.save(tmp_path / "tiny.pt")
    loaded = load_policy(path, candidates=8)
    assert loaded.cfg.diffusion.candidates == 8
    assert load_policy(path).cfg.diffusion.candidates == 1
    out = loaded.predict(tiny_samples[0][0])
    assert all(np.isfinite(p.position).all() for p in out.poses)


@pytest.mark.parametrize("count", [0, 65])
def test_candidate_count_is_validated(count):
    with pytest.raises(ConfigError, match=r"diffusion\.candidates"):
        DiffusionConfig(candidates=count)


def test_a_peract_checkpoint_refuses_candidates(peract_samples, tmp_path):
    from bi3d.policy.peract import PerActPolicy

    policy = PerActPolicy(tiny_peract(2))
    policy.fit_stats(peract_samples)
    path = policy.save(tmp_path / "peract.pt")
    with pytest.raises(CheckpointError, match="candidates"):
        load_policy(path, candidates=4)
