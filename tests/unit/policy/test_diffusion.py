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


DATA_STD = 0.5  # the toy data distribution below: x0 ~ N(0, DATA_STD^2) per coordinate


class _GaussianDenoiser:
    """The exact epsilon predictor for x0 ~ N(0, DATA_STD^2): E[eps | x_t] =
    sqrt(1 - a) x_t / (a s^2 + 1 - a). Unlike the point-mass oracle its x0 estimate depends
    on x_t, so the sampler's path (and any noise it adds) shows in the result.

    Records every timestep it is called with; ``reseed`` re-seeds ``generator`` on the
    first call, i.e. after the sampler drew the initial noise.
    """

    def __init__(self, diff: Diffusion, generator: torch.Generator, reseed: int | None) -> None:
        self.diff, self.generator, self.reseed = diff, generator, reseed
        self.timesteps: list[float] = []
        self.initial: tuple[torch.Tensor, torch.Tensor] | None = None

    def eps(self, sched, x: torch.Tensor, t: int) -> torch.Tensor:
        a = float(sched.alphas_cumprod[t])
        return (1 - a) ** 0.5 * x / (a * DATA_STD**2 + 1 - a)

    def __call__(self, pos: torch.Tensor, rot: torch.Tensor, t: torch.Tensor):
        if self.initial is None:
            self.initial = (pos.clone(), rot.clone())
            if self.reseed is not None:
                self.generator.manual_seed(self.reseed)
        ti = int(t[0])
        assert torch.all(t == t[0])
        self.timesteps.append(float(t[0]))
        logits = torch.zeros(pos.shape[:2])
        return (self.eps(self.diff.pos_schedule, pos, ti),
                self.eps(self.diff.rot_schedule, rot, ti), logits, logits)


def _run(sampler: str, steps: int, reseed: int | None):
    diff = Diffusion(DiffusionConfig(objective="ddpm", sampler=sampler, sampler_steps=steps,
                                     clip_sample=False))
    gen = torch.Generator().manual_seed(0)
    fn = _GaussianDenoiser(diff, gen, reseed)
    pos, rot, _, _ = diff.sample(fn, 64, 2, sampler, steps, torch.device("cpu"), gen)
    return diff, fn, pos, rot


def test_ddim_is_deterministic_given_its_initial_noise_and_ddpm_is_not():
    """DDIM (eta = 0) is a deterministic map of the initial noise; DDPM draws fresh noise
    at every step. Re-seeding the generator once the initial noise is drawn therefore
    changes DDPM's samples and leaves DDIM's bit for bit the same."""
    for sampler in ("ddim", "ddpm"):
        _, fn_a, pos_a, rot_a = _run(sampler, 8, reseed=None)
        _, fn_b, pos_b, rot_b = _run(sampler, 8, reseed=12345)
        assert fn_a.initial is not None and fn_b.initial is not None
        torch.testing.assert_close(fn_a.initial, fn_b.initial, rtol=0, atol=0)  # same start
        same = torch.equal(pos_a, pos_b) and torch.equal(rot_a, rot_b)
        if sampler == "ddim":
            assert same, "DDIM used random numbers after the initial noise"
        else:
            assert not same, "DDPM added no noise after the initial draw"
            assert (pos_a - pos_b).abs().max() > 1e-3


def test_ddpm_visits_every_timestep_and_ddim_the_requested_subset():
    T = DiffusionConfig().train_timesteps
    _, ddpm, _, _ = _run("ddpm", 8, reseed=None)  # DDPM ignores the step count
    assert ddpm.timesteps == [float(t) for t in range(T - 1, -1, -1)]
    _, ddim, _, _ = _run("ddim", 8, reseed=None)
    assert ddim.timesteps == [float(round(x)) for x in torch.linspace(T - 1, 0, 8).tolist()]


def test_ddim_follows_the_eta_zero_update():
    """x_{t'} = sqrt(a_{t'}) x0_hat + sqrt(1 - a_{t'}) eps_hat (Song et al. 2021, eq. 12,
    sigma = 0), written out here independently of the sampler; the last step returns x0_hat."""
    diff, fn, pos, rot = _run("ddim", 8, reseed=None)
    assert fn.initial is not None
    for x, got, sched in ((fn.initial[0], pos, diff.pos_schedule),
                          (fn.initial[1], rot, diff.rot_schedule)):
        x = x.double()
        ts = [int(t) for t in fn.timesteps]
        for i, t in enumerate(ts):
            a = sched.alphas_cumprod[t]
            eps = fn.eps(sched, x, t)
            x0 = (x - (1 - a).sqrt() * eps) / a.sqrt()
            if i + 1 == len(ts):
                x = x0
            else:
                a_prev = sched.alphas_cumprod[ts[i + 1]]
                x = a_prev.sqrt() * x0 + (1 - a_prev).sqrt() * eps
        # float32 in the sampler against float64 here: ~5e-5 apart; a wrong coefficient
        # moves samples by orders of magnitude more.
        torch.testing.assert_close(got.double(), x, atol=5e-4, rtol=0)
