"""Bi3D Diffuser Actor: scene/language/proprio context + a diffusion denoiser over one
keypose token per arm.

Batch dict (A = model arms, N = cameras):
  rgb (B, N, 3, H, W) uint8, depth (B, N, H, W) m, intrinsics (B, N, 3, 3),
  cam_to_world (B, N, 4, 4), lang (B, L, E), lang_mask (B, L) bool,
  proprio_pos (B, A, 3) world m, proprio_rot (B, A, 6), proprio_open (B, A),
  with denoiser.proprio_history = H > 0: history_pos (B, A, H, 3), history_rot (B, A, H, 6),
  history_open (B, A, H) (the H observations before, most recent first),
  training targets: target_pos (B, A, 3), target_rot (B, A, 6), target_open (B, A),
  target_ignore (B, A); optional keys (list[str], feature cache), augment_scales (list[float]).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F  # noqa: N812 (torch idiom)
from torch import Tensor, nn

from bi3d.policy.config import PolicyConfig
from bi3d.policy.diffusion import Diffusion
from bi3d.policy.layers import ContextLayer, DenoiserLayer, Rotary
from bi3d.policy.rope import RotaryPositionEncoding3D
from bi3d.policy.vision import SceneEncoder


class StatsMissingError(RuntimeError):
    """The model's normalisation statistics were never set."""


def timestep_embedding(t: Tensor, dim: int) -> Tensor:
    """Sinusoidal embedding (B,) -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device) / half)
    args = t.float()[:, None] * freqs[None]
    emb = torch.cat([args.cos(), args.sin()], dim=-1)
    return F.pad(emb, (0, dim % 2))


def _mlp(cin: int, dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(cin, dim), nn.GELU(), nn.Linear(dim, dim))


def _mean_over_tokens(lang: Tensor, mask: Tensor) -> Tensor:
    """lang (B, L, E), mask (B, L) bool -> (B, E): the instruction's mean token embedding
    (MiniLM's own sentence embedding), the FiLM conditioning of ``vision.language_film``."""
    m = mask.unsqueeze(-1).to(lang.dtype)
    return (lang * m).sum(1) / m.sum(1).clamp(min=1.0)


def keypose_heatmap_loss(logits: Tensor, points: Tensor, valid: Tensor, target_pos: Tensor,
                         sigma: float) -> Tensor:
    """Cross-entropy of each arm's distribution over the context tokens against a Gaussian
    of its target keypose's distance. logits (B, P, A); points (B, P, 3) and target_pos
    (B, A, 3) world m; valid (B, P) bool (padding tokens get neither score nor weight).
    The target is normalised over the valid tokens, so the nearest tokens win whatever
    the absolute distance; -> () mean over batch and arms."""
    dist2 = torch.cdist(points, target_pos).square()  # (B, P, A)
    off = ~valid.unsqueeze(-1)
    target = torch.softmax((-dist2 / (2 * sigma**2)).masked_fill(off, float("-inf")), dim=1)
    log_prob = torch.log_softmax(logits.masked_fill(off, float("-inf")), dim=1)
    return -(target * log_prob.masked_fill(off, 0.0)).sum(1).mean()


def heatmap_anchor(logits: Tensor, points: Tensor, valid: Tensor, radius: float = 0.0) -> Tensor:
    """Each arm's soft-argmax point of its heatmap: logits (B, P, A), points (B, P, 3),
    valid (B, P) bool -> (B, A, 3) world m (padding tokens take no weight).

    ``radius`` > 0 (m): over the tokens within it of the arm's peak token only, so a heatmap
    split between two objects anchors on the likelier one, not between them."""
    logits = logits.masked_fill(~valid.unsqueeze(-1), float("-inf"))
    if radius > 0:
        peak = logits.argmax(dim=1)  # (B, A)
        peak_points = points.gather(1, peak.unsqueeze(-1).expand(-1, -1, 3))  # (B, A, 3)
        far = torch.cdist(points, peak_points) > radius  # (B, P, A); the peak is never far
        logits = logits.masked_fill(far, float("-inf"))
    weights = torch.softmax(logits, dim=1)
    return torch.einsum("bpa,bpc->bac", weights, points)


@dataclass
class Context:
    """Everything the denoiser reuses across steps for one batch of observations."""

    layer_kv: list[tuple[tuple[Tensor, Tensor], tuple[Tensor, Tensor]]]  # (scene, lang) per layer
    scene_mask: Tensor  # (B, P + A + A·H) bool
    lang_mask: Tensor  # (B, L) bool
    cond: Tensor  # (B, D) proprioception part of the FiLM condition
    # Scene tokens in the loop (denoiser.scene_tokens_in_loop = N), else None:
    loop_tokens: Tensor | None = None  # (B, N, D)
    loop_pos: Tensor | None = None  # (B, N, 3) world m
    loop_mask: Tensor | None = None  # (B, N) bool, valid points
    # The context tokens after the context layers (training.heatmap_loss_weight > 0 only):
    heatmap_logits: Tensor | None = None  # (B, P, A), each arm's score of each token
    scene_points: Tensor | None = None  # (B, P, 3) world m
    scene_valid: Tensor | None = None  # (B, P) bool
    anchor_pos: Tensor | None = None  # (B, A, 3) world m (denoiser.heatmap_anchors only)

    def repeat_each(self, times: int) -> Context:
        """Each observation's context ``times`` times in a row (B -> B·times), for drawing
        several keypose candidates per observation against one encoding."""
        def rep(t: Tensor | None) -> Tensor | None:
            return None if t is None else t.repeat_interleave(times, dim=0)

        # Every tensor field by name, so a field added later is repeated too.
        tensors = {f.name: rep(getattr(self, f.name)) for f in dataclasses.fields(self)
                   if f.name != "layer_kv"}
        layer_kv = [((rep(sk), rep(sv)), (rep(lk), rep(lv)))
                    for (sk, sv), (lk, lv) in self.layer_kv]
        return Context(layer_kv=layer_kv, **tensors)


def medoid_index(pos: Tensor) -> Tensor:
    """pos (B, K, A, 3) world m -> (B,) long: per observation, the candidate whose summed distance
    to the other candidates (both arms' positions added) is smallest. A sample of the
    distribution's bulk, never an average of two modes (which can be a keypose no demo
    has, between two buttons)."""
    flat = pos.transpose(1, 2)  # (B, A, K, 3)
    dist = torch.cdist(flat, flat).sum(1)  # (B, K, K) summed over arms
    return dist.sum(-1).argmin(-1)


class Bi3DDiffuserActor(nn.Module):
    def __init__(self, cfg: PolicyConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d = cfg.denoiser
        D, A = d.width, cfg.num_arms
        self.num_arms = A
        self.encoder = SceneEncoder(cfg.vision, D, cfg.language.embed_dim)
        self.lang_proj = nn.Sequential(nn.Linear(cfg.language.embed_dim, D), nn.LayerNorm(D))
        self.context_layers = nn.ModuleList(
            ContextLayer(D, d.heads, d.ffn_mult, d.dropout) for _ in range(d.context_layers)
        )
        self.rope = RotaryPositionEncoding3D(
            D // d.heads, d.rope_min_wavelength, d.rope_max_wavelength
        )
        self.hand_embed = nn.Embedding(A, D)
        self.proprio_embed = _mlp(3 + 6 + 1, D)
        # How many observations back a history token is (1 = the one before this).
        self.history_embed = (nn.Embedding(d.proprio_history, D) if d.proprio_history
                              else None)
        # Marks the scene tokens that take part in the denoising steps.
        self.loop_embed = nn.Parameter(torch.zeros(D)) if d.scene_tokens_in_loop else None
        self.point_embed = _mlp(3, D) if d.scene_position_embedding else None
        self.proprio_cond = nn.Linear(A * D, D)
        self.pose_embed = _mlp(3 + 6, D)
        self.time_embed = _mlp(D, D)
        self.layers = nn.ModuleList(
            DenoiserLayer(D, d.heads, d.ffn_mult, d.dropout) for _ in range(d.layers)
        )
        self.out_norm = nn.LayerNorm(D)
        self.pos_head = nn.Linear(D, 3)
        self.rot_head = nn.Linear(D, 6)
        self.open_head = nn.Linear(D, 1)
        self.ignore_head = nn.Linear(D, 1)
        self.heatmap_head = (nn.Linear(D, A) if cfg.training.heatmap_loss_weight > 0
                             else None)
        self.anchor_embed = _mlp(3, D) if d.heatmap_anchors else None
        # Per-arm workspace bounds (A, 2, 3): [lo, hi] of the keypose positions, world m.
        self.register_buffer("pos_bounds", torch.zeros(A, 2, 3))
        self.register_buffer("stats_ready", torch.tensor(False))
        self.diffusion = Diffusion(cfg.diffusion)

    # ---- normalisation --------------------------------------------------------------
    def set_stats(self, pos_bounds: Tensor) -> None:
        """pos_bounds (A, 2, 3) lower / upper corner per arm."""
        if pos_bounds.shape != self.pos_bounds.shape:
            raise ValueError(f"pos_bounds must be {tuple(self.pos_bounds.shape)}")
        if not bool((pos_bounds[:, 1] > pos_bounds[:, 0]).all()):
            raise ValueError("pos_bounds upper corner must exceed the lower one on every axis")
        self.pos_bounds.copy_(pos_bounds)
        self.stats_ready.fill_(True)

    def _require_stats(self) -> None:
        if not bool(self.stats_ready):
            raise StatsMissingError(
                "normalisation stats are not set: call policy.fit_stats(samples) on the "
                "training set before training, or load a checkpoint that contains them"
            )

    def _normalize_scene(self, points: Tensor) -> Tensor:
        """World points (..., 3) -> the scene box mapped to [-1, 1], clamped to [-1.5, 1.5]
        (padding points sit at the origin, which may be outside the box)."""
        b = self.encoder.scene_bounds
        return (2 * (points - b[:3]) / (b[3:] - b[:3]) - 1).clamp(-1.5, 1.5)

    def normalize_pos(self, pos: Tensor) -> Tensor:
        lo, hi = self.pos_bounds[:, 0], self.pos_bounds[:, 1]
        return 2 * (pos - lo) / (hi - lo) - 1

    def denormalize_pos(self, pos: Tensor) -> Tensor:
        lo, hi = self.pos_bounds[:, 0], self.pos_bounds[:, 1]
        return (pos + 1) / 2 * (hi - lo) + lo

    # ---- context (once per observation) ---------------------------------------------
    def encode(self, batch: dict,
               forced_anchor: tuple[Tensor, Tensor] | None = None) -> Context:
        """The observation's context. ``forced_anchor`` (training's anchor teacher forcing
        only): anchors (B, A, 3) world m and rows (B,) bool; those rows take these anchors
        instead of their heatmap's."""
        self._require_stats()
        tokens, points, valid = self.encoder(
            batch["rgb"],
            batch["depth"],
            batch["intrinsics"],
            batch["cam_to_world"],
            augment_scales=batch.get("augment_scales"),
            cache_keys=batch.get("keys"),
            film=_mean_over_tokens(batch["lang"], batch["lang_mask"])
            if self.cfg.vision.language_film else None,
        )
        if self.point_embed is not None:  # where each token is, in its value too
            tokens = tokens + self.point_embed(self._normalize_scene(points))
        lang = self.lang_proj(batch["lang"])
        lang_mask = batch["lang_mask"]
        rotary = self.rope(points)
        for layer in self.context_layers:
            tokens = layer(tokens, rotary, lang, lang_mask)
        heat = None
        if self.heatmap_head is not None:
            heat = self.heatmap_head(tokens)
        prop_pos = batch["proprio_pos"]
        prop = (self.proprio_embed(self._proprio_input(
                    prop_pos, batch["proprio_rot"], batch["proprio_open"]))
                + self.hand_embed.weight)
        extra, extra_pos = [prop], [prop_pos]
        if self.history_embed is not None:
            hist, hist_pos = self._history_tokens(batch)
            extra.append(hist)
            extra_pos.append(hist_pos)
        if self.anchor_embed is not None:
            anchor = heatmap_anchor(heat.detach(), points, valid,  # its own loss trains it
                                    self.cfg.denoiser.heatmap_anchor_radius)
            if forced_anchor is not None:
                forced, rows = forced_anchor
                anchor = torch.where(rows[:, None, None], forced, anchor)
            extra.append(self.anchor_embed(self.normalize_pos(anchor)) + self.hand_embed.weight)
            extra_pos.append(anchor)
        scene = torch.cat([tokens, *extra], dim=1)
        scene_pos = torch.cat([points, *extra_pos], dim=1)
        n_extra = scene.shape[1] - tokens.shape[1]
        scene_mask = torch.cat([valid, valid.new_ones(valid.shape[0], n_extra)], dim=1)
        scene_rotary = self.rope(scene_pos)
        layer_kv = [layer.context_kv(scene, scene_rotary, lang) for layer in self.layers]
        ctx = Context(layer_kv, scene_mask, lang_mask, self.proprio_cond(prop.flatten(1)))
        if heat is not None:
            ctx.heatmap_logits, ctx.scene_points, ctx.scene_valid = heat, points, valid
        if self.anchor_embed is not None:
            ctx.anchor_pos = anchor
        n_loop = self.cfg.denoiser.scene_tokens_in_loop
        if n_loop:  # farthest-point order: the first N are spread over the scene
            ctx.loop_tokens = tokens[:, :n_loop] + self.loop_embed
            ctx.loop_pos, ctx.loop_mask = points[:, :n_loop], valid[:, :n_loop]
        return ctx

    def _proprio_input(self, pos: Tensor, rot: Tensor, opened: Tensor) -> Tensor:
        """pos (B, A, 3) world m, rot (B, A, 6), opened (B, A) -> (B, A, 10); positions
        normalised per arm."""
        return torch.cat([self.normalize_pos(pos), rot, opened.float()[..., None] * 2 - 1],
                         dim=-1)

    def _history_tokens(self, batch: dict) -> tuple[Tensor, Tensor]:
        """history_pos (B, A, H, 3), history_rot (B, A, H, 6), history_open (B, A, H) ->
        tokens (B, A·H, D) and their world positions (B, A·H, 3): each embedded like the
        current proprioception, plus its arm and how far back it is."""
        pos = batch["history_pos"]
        B, A, H = pos.shape[:3]
        flat = self._proprio_input(  # arms stay on dim 1, so per-arm normalisation applies
            pos.transpose(1, 2).reshape(B * H, A, 3),
            batch["history_rot"].transpose(1, 2).reshape(B * H, A, 6),
            batch["history_open"].transpose(1, 2).reshape(B * H, A))
        emb = self.proprio_embed(flat).reshape(B, H, A, -1).transpose(1, 2)  # (B, A, H, D)
        emb = emb + self.hand_embed.weight[:, None] + self.history_embed.weight[None]
        return emb.reshape(B, A * H, -1), pos.reshape(B, A * H, 3)

    # ---- denoiser (every step) ------------------------------------------------------
    def denoise(
        self, ctx: Context, pos_t: Tensor, rot_t: Tensor, t: Tensor
    ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Normalised noisy pos (B, A, 3), rot (B, A, 6), timestep (B,) ->
        pos out (B, A, 3), rot out (B, A, 6), open logit (B, A), ignore logit (B, A)."""
        D = self.cfg.denoiser.width
        x = self.pose_embed(torch.cat([pos_t, rot_t], dim=-1)) + self.hand_embed.weight
        cond = self.time_embed(timestep_embedding(t, D)) + ctx.cond
        # Queries sit at their current noisy position in the world (clamped: pure noise
        # would put them metres away, where RoPE phases carry no information).
        positions = self.denormalize_pos(pos_t.clamp(-1.5, 1.5))
        self_mask = None
        if ctx.loop_tokens is not None:
            x = torch.cat([x, ctx.loop_tokens], dim=1)
            positions = torch.cat([positions, ctx.loop_pos], dim=1)
            self_mask = torch.cat([ctx.loop_mask.new_ones(x.shape[0], self.num_arms),
                                   ctx.loop_mask], dim=1)
        rotary: Rotary = self.rope(positions)
        for layer, (scene_kv, lang_kv) in zip(self.layers, ctx.layer_kv, strict=True):
            x = layer(x, rotary, cond, scene_kv, lang_kv, ctx.lang_mask, ctx.scene_mask,
                      self_mask)
        x = self.out_norm(x[:, : self.num_arms])
        pos = self.pos_head(x)
        if self.cfg.denoiser.anchor_residual:  # the clean position as an offset from it
            pos = pos + self.normalize_pos(ctx.anchor_pos)
        return (
            pos,
            self.rot_head(x),
            self.open_head(x)[..., 0],
            self.ignore_head(x)[..., 0],
        )

    # ---- training -------------------------------------------------------------------
    def forward(self, batch: dict) -> dict[str, Tensor]:
        """Training losses: 30·L1(pos) + 10·L1(rot) + BCE(open) + BCE(ignore collision), plus
        the keypose heatmap's cross-entropy where training.heatmap_loss_weight > 0 (and
        training.anchor_teacher_forcing's share of the batch anchored on its noised
        target)."""
        tc = self.cfg.training
        forced_anchor = None
        if self.training and tc.anchor_teacher_forcing > 0:  # never in a validation loss
            target = batch["target_pos"]
            rows = torch.rand(target.shape[0], device=target.device) < tc.anchor_teacher_forcing
            forced_anchor = (target + tc.anchor_teacher_noise * torch.randn_like(target), rows)
        ctx = self.encode(batch, forced_anchor)
        pos0 = self.normalize_pos(batch["target_pos"])
        rot0 = batch["target_rot"]
        pos_t, rot_t, t, tgt_pos, tgt_rot = self.diffusion.training_inputs(pos0, rot0)
        pos_out, rot_out, open_logit, ignore_logit = self.denoise(ctx, pos_t, rot_t, t)
        losses = {
            "position": F.l1_loss(pos_out, tgt_pos),
            "rotation": F.l1_loss(rot_out, tgt_rot),
            "open": F.binary_cross_entropy_with_logits(open_logit, batch["target_open"].float()),
            "ignore_collision": F.binary_cross_entropy_with_logits(
                ignore_logit, batch["target_ignore"].float()
            ),
        }
        losses["loss"] = (
            tc.position_loss_weight * losses["position"]
            + tc.rotation_loss_weight * losses["rotation"]
            + tc.open_loss_weight * losses["open"]
            + tc.ignore_collision_loss_weight * losses["ignore_collision"]
        )
        if ctx.heatmap_logits is not None:
            losses["heatmap"] = keypose_heatmap_loss(
                ctx.heatmap_logits, ctx.scene_points, ctx.scene_valid, batch["target_pos"],
                tc.heatmap_sigma)
            losses["loss"] = losses["loss"] + tc.heatmap_loss_weight * losses["heatmap"]
        return losses

    # ---- inference ------------------------------------------------------------------
    @torch.no_grad()
    def sample(
        self,
        batch: dict,
        sampler: str | None = None,
        steps: int | None = None,
        generator: torch.Generator | None = None,
        candidates: int | None = None,
    ) -> dict[str, Tensor]:
        """-> pos (B, A, 3) world m, rot6d (B, A, 6), open (B, A) prob, ignore (B, A) prob.

        With ``candidates`` K > 1 (default ``diffusion.candidates``) each observation's
        context is encoded once, K keypose pairs are denoised from K noises, and the
        medoid of their positions is answered (``medoid_index``)."""
        dc = self.cfg.diffusion
        sampler = sampler or dc.sampler
        steps = steps or dc.sampler_steps
        K = dc.candidates if candidates is None else candidates
        if K < 1:
            raise ValueError(f"candidates={K}: draw at least 1 keypose pair per observation")
        ctx = self.encode(batch)
        B = batch["rgb"].shape[0]
        if K > 1:
            ctx = ctx.repeat_each(K)
        pos, rot, open_logit, ignore_logit = self.diffusion.sample(
            lambda p, r, t: self.denoise(ctx, p, r, t),
            B * K,
            self.num_arms,
            sampler,
            steps,
            batch["rgb"].device,
            generator,
        )
        if K > 1:  # the medoid in metres: the normalised axes have unequal scales
            world = self.denormalize_pos(pos).reshape(B, K, self.num_arms, 3)
            pick = medoid_index(world)
            rows = torch.arange(B, device=pick.device) * K + pick
            pos, rot, open_logit, ignore_logit = (
                x[rows] for x in (pos, rot, open_logit, ignore_logit))
        return {
            "pos": self.denormalize_pos(pos),
            "rot6d": rot,
            "open": torch.sigmoid(open_logit),
            "ignore": torch.sigmoid(ignore_logit),
        }
