"""Noise schedules, training targets and samplers (DDPM, DDIM, flow matching).

Positions and rotations are diffused jointly with their own schedules (3D Diffuser
Actor: scaled-linear for positions, squared-cosine for rotations). Everything runs in the
normalised pose space: position in [-1, 1] per axis, rotation as 6D.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from bi3d.policy.config import DiffusionConfig

# denoise_fn(pos_t (B, A, 3), rot_t (B, A, 6), t (B,) model timestep) ->
#   (pos_out (B, A, 3), rot_out (B, A, 6), open_logit (B, A), ignore_logit (B, A))
DenoiseFn = Callable[[Tensor, Tensor, Tensor], tuple[Tensor, Tensor, Tensor, Tensor]]

FLOW_TIME_SCALE = 1000.0  # flow time t in [0, 1] is fed to the timestep embedding as t*1000


def make_betas(name: str, steps: int, beta_start: float, beta_end: float) -> Tensor:
    if name == "linear":
        return torch.linspace(beta_start, beta_end, steps, dtype=torch.float64)
    if name == "scaled_linear":
        return torch.linspace(beta_start**0.5, beta_end**0.5, steps, dtype=torch.float64) ** 2

    def alpha_bar(t: float) -> float:  # squaredcos_cap_v2 (Nichol & Dhariwal 2021)
        return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2

    betas = [
        min(1 - alpha_bar((i + 1) / steps) / alpha_bar(i / steps), 0.999) for i in range(steps)
    ]
    return torch.tensor(betas, dtype=torch.float64)


@dataclass
class Schedule:
    betas: Tensor  # (T,) float64
    alphas_cumprod: Tensor  # (T,)

    @classmethod
    def build(cls, name: str, cfg: DiffusionConfig) -> Schedule:
        betas = make_betas(name, cfg.train_timesteps, cfg.beta_start, cfg.beta_end)
        return cls(betas, torch.cumprod(1 - betas, 0))

    def add_noise(self, x0: Tensor, noise: Tensor, t: Tensor) -> Tensor:
        """x0, noise (B, ...), t (B,) long -> x_t."""
        a = self.alphas_cumprod.to(x0.device)[t].float().view(-1, *([1] * (x0.dim() - 1)))
        return a.sqrt() * x0 + (1 - a).sqrt() * noise


class Diffusion:
    """Training targets and samplers for the configured objective."""

    def __init__(self, cfg: DiffusionConfig) -> None:
        self.cfg = cfg
        self.pos_schedule = Schedule.build(cfg.position_schedule, cfg)
        self.rot_schedule = Schedule.build(cfg.rotation_schedule, cfg)

    # ---- training -------------------------------------------------------------------
    def training_inputs(
        self, pos0: Tensor, rot0: Tensor, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """Clean (B, A, 3), (B, A, 6) -> noisy pos, noisy rot, model timestep (B,),
        target pos, target rot (noise for DDPM, velocity noise - x0 for flow)."""
        B = pos0.shape[0]
        dev = pos0.device
        n_pos = torch.randn(pos0.shape, generator=generator, device=dev)
        n_rot = torch.randn(rot0.shape, generator=generator, device=dev)
        if self.cfg.objective == "ddpm":
            t = torch.randint(0, self.cfg.train_timesteps, (B,), generator=generator, device=dev)
            pos_t = self.pos_schedule.add_noise(pos0, n_pos, t)
            rot_t = self.rot_schedule.add_noise(rot0, n_rot, t)
            if self.cfg.prediction == "sample":
                return pos_t, rot_t, t.float(), pos0, rot0
            return pos_t, rot_t, t.float(), n_pos, n_rot
        # Flow matching (rectified flow): x_t = (1 - t) x0 + t noise, v = noise - x0.
        # Logit-normal times weight the middle of the path, as in SD3 / 3D FlowMatch Actor.
        s = torch.sigmoid(torch.randn(B, generator=generator, device=dev)).view(B, 1, 1)
        pos_t = (1 - s) * pos0 + s * n_pos
        rot_t = (1 - s) * rot0 + s * n_rot
        if self.cfg.prediction == "sample":
            return pos_t, rot_t, s.view(B) * FLOW_TIME_SCALE, pos0, rot0
        return pos_t, rot_t, s.view(B) * FLOW_TIME_SCALE, n_pos - pos0, n_rot - rot0

    # ---- sampling -------------------------------------------------------------------
    def sample(
        self,
        fn: DenoiseFn,
        batch: int,
        arms: int,
        sampler: str,
        steps: int,
        device: torch.device,
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """-> clean pos (B, A, 3), rot (B, A, 6), open logit (B, A), ignore logit (B, A)."""
        pos = torch.randn(batch, arms, 3, generator=generator, device=device)
        rot = torch.randn(batch, arms, 6, generator=generator, device=device)
        if sampler == "flow":
            if self.cfg.objective != "flow":
                raise ValueError("the flow sampler needs a model trained with objective='flow'")
            return self._sample_flow(fn, pos, rot, steps)
        if self.cfg.objective != "ddpm":
            raise ValueError(f"sampler {sampler!r} needs objective='ddpm'; use sampler='flow'")
        T = self.cfg.train_timesteps
        if sampler == "ddpm":
            timesteps = list(range(T - 1, -1, -1))
        elif sampler == "ddim":
            timesteps = sorted(
                {round(x) for x in torch.linspace(T - 1, 0, steps).tolist()}, reverse=True
            )
        else:
            raise ValueError(f"unknown sampler {sampler!r}: use 'ddpm', 'ddim' or 'flow'")
        out = None
        for i, t in enumerate(timesteps):
            t_prev = timesteps[i + 1] if i + 1 < len(timesteps) else -1
            tt = torch.full((batch,), float(t), device=device)
            out = fn(pos, rot, tt)
            stochastic = sampler == "ddpm"
            pos = self._step(self.pos_schedule, pos, out[0], t, t_prev, stochastic, generator)
            rot = self._step(self.rot_schedule, rot, out[1], t, t_prev, stochastic, generator)
        assert out is not None
        return pos, rot, out[2], out[3]

    def _step(
        self,
        sched: Schedule,
        x: Tensor,
        eps: Tensor,
        t: int,
        t_prev: int,
        stochastic: bool,
        generator: torch.Generator | None,
    ) -> Tensor:
        a_t = float(sched.alphas_cumprod[t])
        a_prev = float(sched.alphas_cumprod[t_prev]) if t_prev >= 0 else 1.0
        if self.cfg.prediction == "sample":  # the network gave x0; derive the noise
            x0 = eps
            eps = (x - math.sqrt(a_t) * x0) / math.sqrt(1 - a_t)
        else:
            x0 = (x - math.sqrt(1 - a_t) * eps) / math.sqrt(a_t)
        if self.cfg.clip_sample:
            x0 = x0.clamp(-1, 1)
            eps = (x - math.sqrt(a_t) * x0) / math.sqrt(1 - a_t)
        if t_prev < 0:
            return x0
        if not stochastic:  # DDIM, eta = 0
            return math.sqrt(a_prev) * x0 + math.sqrt(1 - a_prev) * eps
        # DDPM posterior q(x_{t-1} | x_t, x0) with the "fixed small" variance.
        beta = 1 - a_t / a_prev
        mean = (math.sqrt(a_prev) * beta / (1 - a_t)) * x0 + (
            math.sqrt(1 - beta) * (1 - a_prev) / (1 - a_t)
        ) * x
        var = beta * (1 - a_prev) / (1 - a_t)
        noise = torch.randn(x.shape, generator=generator, device=x.device)
        return mean + math.sqrt(max(var, 1e-20)) * noise

    def _sample_flow(
        self, fn: DenoiseFn, pos: Tensor, rot: Tensor, steps: int
    ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Euler integration of dx/dt = v from t = 1 (noise) to t = 0 (data)."""
        B = pos.shape[0]
        times = torch.linspace(1.0, 0.0, steps + 1).tolist()
        out = None
        for t, t_next in itertools.pairwise(times):
            tt = torch.full((B,), t * FLOW_TIME_SCALE, device=pos.device)
            out = fn(pos, rot, tt)
            dt = t_next - t
            v_pos, v_rot = out[0], out[1]
            if self.cfg.prediction == "sample":  # x_t = (1 - t) x0 + t noise => v = (x_t - x0) / t
                v_pos, v_rot = (pos - v_pos) / t, (rot - v_rot) / t
            pos = pos + dt * v_pos
            rot = rot + dt * v_rot
        assert out is not None
        if self.cfg.clip_sample:
            pos, rot = pos.clamp(-1, 1), rot.clamp(-1, 1)
        return pos, rot, out[2], out[3]
