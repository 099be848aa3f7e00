"""Vision: per-camera RGB -> 1/8-resolution features, each lifted to its world-frame 3D point,
all cameras merged with a learned camera embedding, farthest-point sampled to the context."""

from __future__ import annotations

import itertools

import torch
import torch.nn.functional as F  # noqa: N812 (torch idiom)
from torch import Tensor, nn

from bi3d.policy.config import VisionConfig
from bi3d.policy.mobilenet import IMAGENET_MEAN, IMAGENET_STD, load_mobilenet_v2
from bi3d.policy.pointcloud import (
    backproject_depth,
    farthest_point_sampling,
    inside_bounds,
    subsample_points,
)
from bi3d.policy.precision import bf16_autocast

STRIDE = 8


class SmallCNN(nn.Module):
    """A from-scratch backbone: three stride-2 stages to 1/8 resolution.

    With ``film_dim`` set, each stage's output is FiLM-modulated by a conditioning vector
    (B, film_dim), the instruction's, before its last activation (RT-1's FiLM-EfficientNet).
    The generators start at zero, so training starts from the unconditioned network.
    """

    STAGE_LAYERS = 6  # conv, norm, act, conv, norm, act
    FILM_AFTER = 4  # the stage's second norm: modulate what the last activation sees

    def __init__(self, out_channels: int, film_dim: int | None = None) -> None:
        super().__init__()
        chans = (3, 32, 48, out_channels)
        layers: list[nn.Module] = []
        for cin, cout in itertools.pairwise(chans):
            layers += [
                nn.Conv2d(cin, cout, 3, 2, 1),
                nn.GroupNorm(8, cout),
                nn.GELU(),
                nn.Conv2d(cout, cout, 3, 1, 1),
                nn.GroupNorm(8, cout),
                nn.GELU(),
            ]
        self.net = nn.Sequential(*layers)
        self.out_channels = out_channels
        self.film: nn.ModuleList | None = None
        if film_dim is not None:
            self.film = nn.ModuleList(nn.Linear(film_dim, 2 * c) for c in chans[1:])
            for gen in self.film:
                nn.init.zeros_(gen.weight)
                nn.init.zeros_(gen.bias)

    def forward(self, rgb: Tensor, film: Tensor | None = None) -> Tensor:
        """rgb (B, 3, H, W) in [0, 1], film (B, film_dim) -> (B, C, H/8, W/8)."""
        x = rgb * 2 - 1
        if self.film is None:
            return self.net(x)
        if film is None:
            raise ValueError("this backbone is FiLM-conditioned: pass the conditioning vector")
        for i, layer in enumerate(self.net):
            x = layer(x)
            stage, j = divmod(i, self.STAGE_LAYERS)
            if j == self.FILM_AFTER:
                gamma, beta = self.film[stage](film.to(x.dtype)).chunk(2, dim=-1)
                x = x * (1 + gamma[:, :, None, None]) + beta[:, :, None, None]
        return x


class FrozenMobileNet(nn.Module):
    """ImageNet MobileNetV2, frozen: stride-8 map + upsampled stride-16 map (128 ch)."""

    def __init__(self) -> None:
        super().__init__()
        self.trunk = load_mobilenet_v2().eval().requires_grad_(False)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), False)
        self.out_channels = self.trunk.STRIDE8_CHANNELS + self.trunk.STRIDE16_CHANNELS

    def train(self, mode: bool = True) -> FrozenMobileNet:  # BatchNorm stays in eval
        super().train(mode)
        self.trunk.eval()
        return self

    @torch.no_grad()
    def forward(self, rgb: Tensor) -> Tensor:
        s8, s16 = self.trunk((rgb - self.mean) / self.std)
        return torch.cat([s8, F.interpolate(s16, size=s8.shape[-2:], mode="bilinear")], 1)


class FiLMProjection(nn.Module):
    """Per-pixel features -> tokens, FiLM-modulated by a conditioning vector between two
    linear layers: ``vision.language_film`` for a frozen backbone, whose cached features
    cannot depend on the instruction. The activation after the modulation is there so the
    instruction can gate features, not only rescale them (on lift_ball its heatmap learns
    the named colour slowly, and the first keypose follows it once the anchor radius and
    the anchor offset, denoiser.anchor_residual, are on: docs/results/ablation); the
    generator starts at zero, so training starts from the unconditioned projection."""

    def __init__(self, in_channels: int, width: int, film_dim: int) -> None:
        super().__init__()
        self.inp = nn.Sequential(nn.Linear(in_channels, width), nn.LayerNorm(width))
        self.film = nn.Linear(film_dim, 2 * width)
        nn.init.zeros_(self.film.weight)
        nn.init.zeros_(self.film.bias)
        self.out = nn.Sequential(nn.GELU(), nn.Linear(width, width), nn.LayerNorm(width))

    def forward(self, feats: Tensor, film: Tensor) -> Tensor:
        """feats (B, ..., C), film (B, film_dim) -> (B, ..., width)."""
        x = self.inp(feats)
        gamma, beta = self.film(film).chunk(2, dim=-1)
        shape = (x.shape[0],) + (1,) * (x.dim() - 2) + (x.shape[-1],)
        return self.out(x * (1 + gamma.view(shape)) + beta.view(shape))


def rescale_maps(
    maps: list[Tensor], modes: list[str], scale: float, generator: torch.Generator | None = None
) -> list[Tensor]:
    """Zoom every (N, C, H, W) map of one sample by ``scale`` about a random centre.

    Zooming the RGB and the per-pixel world points together is a consistent camera zoom
    (3D Diffuser Actor's rescale augmentation). Zoom-in crops; zoom-out pads by edge
    replication so every pixel keeps a real 3D point.
    """
    H, W = maps[0].shape[-2:]
    h, w = max(1, round(H * scale)), max(1, round(W * scale))
    out = []
    oy = int(torch.randint(0, abs(h - H) + 1, (1,), generator=generator))
    ox = int(torch.randint(0, abs(w - W) + 1, (1,), generator=generator))
    for m, mode in zip(maps, modes, strict=True):
        kw = {"align_corners": False} if mode == "bilinear" else {}
        r = F.interpolate(m, size=(h, w), mode=mode, **kw)
        if scale >= 1:
            r = r[..., oy : oy + H, ox : ox + W]
        else:
            r = F.pad(r, (ox, W - w - ox, oy, H - h - oy), mode="replicate")
        out.append(r)
    return out


class SceneEncoder(nn.Module):
    """Batch of RGB-D views -> context tokens (B, P, D) with world positions (B, P, 3)."""

    def __init__(self, cfg: VisionConfig, width: int, language_dim: int | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        if cfg.language_film and language_dim is None:
            raise ValueError("vision.language_film needs the language embedding width")
        self.frozen = cfg.backbone == "mobilenet_v2"
        # Where the instruction's FiLM goes: into the trained backbone's stages, or into the
        # projection of a frozen backbone's (cached) features.
        self.backbone_film = cfg.language_film and not self.frozen
        self.projection_film = cfg.language_film and self.frozen
        if self.frozen:
            self.backbone: nn.Module = FrozenMobileNet()
        else:
            film_dim = language_dim if self.backbone_film else None
            self.backbone = SmallCNN(cfg.backbone_channels, film_dim)
        channels = self.backbone.out_channels
        self.proj: nn.Module = (
            FiLMProjection(channels, width, language_dim) if self.projection_film
            else nn.Sequential(nn.Linear(channels, width), nn.LayerNorm(width)))
        self.camera_embed = nn.Embedding(len(cfg.cameras), width)
        self.register_buffer("scene_bounds", torch.tensor(cfg.scene_bounds), persistent=False)
        self._feature_cache: dict[str, Tensor] = {}  # frozen backbone: key -> (N, C, h, w)

    def clear_cache(self) -> None:
        self._feature_cache.clear()

    def _features(
        self, rgb: Tensor, keys: list[str] | None, film: Tensor | None = None
    ) -> Tensor:
        """rgb (B, N, 3, H, W) float, film (B, E) or None -> (B, N, C, h, w)."""
        if self.frozen and self.cfg.cache_frozen_features and keys is not None:
            return self._cached_features(rgb, keys)
        return self._backbone_features(rgb, film)

    def _cached_features(self, rgb: Tensor, keys: list[str]) -> Tensor:
        """rgb (B, N, 3, H, W) -> (B, N, C, h, w) of the frozen backbone, running it only on
        the samples whose key is not cached yet. Computing just those (not the whole batch
        whenever one key is new) makes the cache fill in one pass over the dataset: with
        random batches, a batch with every key cached only becomes likely after most
        samples have been drawn a few times."""
        missing = [i for i, k in enumerate(keys) if k not in self._feature_cache]
        if missing:
            fresh = self._backbone_features(rgb[missing], None)
            for i, f in zip(missing, fresh, strict=True):
                self._feature_cache[keys[i]] = f.detach().to("cpu", torch.float16)
        return torch.stack([self._feature_cache[k] for k in keys]).to(rgb.device).float()

    def _backbone_features(self, rgb: Tensor, film: Tensor | None) -> Tensor:
        """rgb (B, N, 3, H, W), film (B, E) or None -> (B, N, C, h, w), uncached."""
        B, N = rgb.shape[:2]
        with bf16_autocast(rgb.device.type, self.cfg.bf16_backbone):
            if self.backbone_film:  # every camera of a sample gets its instruction's FiLM
                feats = self.backbone(rgb.flatten(0, 1), film.repeat_interleave(N, dim=0))
            else:
                feats = self.backbone(rgb.flatten(0, 1))
        return feats.float().unflatten(0, (B, N))

    def forward(
        self,
        rgb: Tensor,
        depth: Tensor,
        intrinsics: Tensor,
        cam_to_world: Tensor,
        augment_scales: list[float] | None = None,
        cache_keys: list[str] | None = None,
        film: Tensor | None = None,
    ) -> tuple[Tensor, Tensor, Tensor]:
        """rgb (B, N, 3, H, W) uint8 or [0, 1] float; depth (B, N, H, W) m;
        intrinsics (B, N, 3, 3); cam_to_world (B, N, 4, 4); film (B, E), the instruction's
        pooled embedding (``vision.language_film`` only).

        Returns tokens (B, P, D), positions (B, P, 3) world m, valid (B, P) bool.
        ``augment_scales`` (one per sample, 1.0 = none) turns on the rescale augmentation.
        """
        if rgb.dtype == torch.uint8:
            rgb = rgb.float() / 255.0
        B, N = rgb.shape[:2]
        depth_ok = depth > 0
        xyz = backproject_depth(depth, intrinsics, cam_to_world)  # (B, N, 3, H, W)
        augment = augment_scales is not None and any(s != 1.0 for s in augment_scales)
        if augment and not self.frozen:  # zoom images and points together, pre-backbone
            pairs = [
                rescale_maps([r, x, d[:, None].float()], ["bilinear", "nearest", "nearest"], s)
                for r, x, d, s in zip(rgb, xyz, depth_ok, augment_scales, strict=True)
            ]
            rgb = torch.stack([p[0] for p in pairs])
            xyz = torch.stack([p[1] for p in pairs])
            depth_ok = torch.stack([p[2][:, 0] > 0.5 for p in pairs])
        if self.cfg.language_film and film is None:
            raise ValueError("vision.language_film is on: pass the instruction's embedding")
        feats = self._features(rgb, None if augment and not self.frozen else cache_keys, film)
        pts = subsample_points(xyz, STRIDE, self.cfg.depth_pooling)  # (B, N, 3, h, w)
        ok = depth_ok[..., STRIDE // 2 :: STRIDE, STRIDE // 2 :: STRIDE]
        if augment and self.frozen:  # cached features: zoom the feature and point maps
            trip = [
                rescale_maps([f, p, o[:, None].float()], ["bilinear", "nearest", "nearest"], s)
                for f, p, o, s in zip(feats, pts, ok, augment_scales, strict=True)
            ]
            feats = torch.stack([t[0] for t in trip])
            pts = torch.stack([t[1] for t in trip])
            ok = torch.stack([t[2][:, 0] > 0.5 for t in trip])
        h, w = feats.shape[-2:]
        pixels = feats.permute(0, 1, 3, 4, 2)  # (B, N, h, w, C)
        tokens = self.proj(pixels, film) if self.projection_film else self.proj(pixels)
        tokens = tokens + self.camera_embed.weight[:N, None, None, :]
        tokens = tokens.reshape(B, N * h * w, -1)
        points = pts.permute(0, 1, 3, 4, 2).reshape(B, N * h * w, 3)
        valid = ok.reshape(B, -1) & inside_bounds(points, self.scene_bounds)
        valid &= torch.isfinite(points).all(-1)
        points = torch.nan_to_num(points, nan=0.0, posinf=0.0, neginf=0.0)
        with torch.no_grad():
            idx = farthest_point_sampling(points.detach(), self.cfg.context_tokens, valid)
        gather = idx.unsqueeze(-1)
        tokens = tokens.gather(1, gather.expand(-1, -1, tokens.shape[-1]))
        points = points.gather(1, gather.expand(-1, -1, 3))
        return tokens, points, valid.gather(1, idx)
