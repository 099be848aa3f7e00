import pytest
import torch

from bi3d.policy.config import DiffusionConfig
from bi3d.policy.diffusion import Diffusion, make_betas


def test_schedules():
    for name in ("scaled_linear", "linear", "squaredcos_cap_v2"):
        b = make_betas(name, 100, 1e-4, 0.02)
        assert b.shape == (100,) and (b > 0).all() and (b < 1).all()
    sl = make_betas("scaled_linear", 100, 1e-4, 0.02)
    assert sl[0] == pytest.approx(1e-4) and sl[-1] == pytest.approx(0.02)


def _oracle(x0_pos, x0_rot, diff: Diffusion):
    """A perfect epsilon / velocity / clean-sample predictor for a known clean sample."""

    def fn(pos, rot, t):
        B, A = pos.shape[:2]
        logits = torch.zeros(B, A)
        if diff.cfg.prediction == "sample":
            return x0_pos.clone(), x0_rot.clone(), logits, logits
        if diff.cfg.objective == "flow":
            s = (t / 1000.0).view(-1, 1, 1)
            return (pos - x0_pos) / s, (rot - x0_rot) / s, logits, logits
        ti = t.long()
        ap = diff.pos_schedule.alphas_cumprod[ti].float().view(-1, 1, 1)
        ar = diff.rot_schedule.alphas_cumprod[ti].float().view(-1, 1, 1)
        return (
            (pos - ap.sqrt() * x0_pos) / (1 - ap).sqrt(),
            (rot - ar.sqrt() * x0_rot) / (1 - ar).sqrt(),
            logits,
            logits,
        )

    return fn


@pytest.mark.parametrize("prediction", ["epsilon", "sample"])
@pytest.mark.parametrize(
    "sampler,objective,steps", [("ddpm", "ddpm", 100), ("ddim", "ddpm", 8), ("flow", "flow", 5)]
)
def test_samplers_shapes_and_oracle_recovery(sampler, objective, steps, prediction):
    diff = Diffusion(
        DiffusionConfig(
            objective=objective,
            sampler=sampler,
            prediction=prediction,
            sampler_steps=min(steps, 100),
        )
    )
    x0p = torch.rand(3, 2, 3) * 1.6 - 0.8
    x0r = torch.rand(3, 2, 6) * 1.6 - 0.8
    gen = torch.Generator().manual_seed(0)
    pos, rot, o, i = diff.sample(
        _oracle(x0p, x0r, diff), 3, 2, sampler, steps, torch.device("cpu"), gen
    )
    assert pos.shape == (3, 2, 3) and rot.shape == (3, 2, 6)
    assert o.shape == (3, 2) and i.shape == (3, 2)
    torch.testing.assert_close(pos, x0p, atol=1e-4, rtol=0)
    torch.testing.assert_close(rot, x0r, atol=1e-4, rtol=0)


def test_training_inputs():
    for objective in ("ddpm", "flow"):
        diff = Diffusion(
            DiffusionConfig(objective=objective, sampler="flow" if objective == "flow" else "ddim")
        )
        out = diff.training_inputs(torch.zeros(4, 2, 3), torch.zeros(4, 2, 6))
        assert [tuple(x.shape) for x in out] == [(4, 2, 3), (4, 2, 6), (4,), (4, 2, 3), (4, 2, 6)]


def test_sampler_objective_mismatch():
    diff = Diffusion(DiffusionConfig())
    with pytest.raises(ValueError, match="objective='flow'"):
        diff.sample(lambda *a: None, 1, 2, "flow", 5, torch.device("cpu"))
