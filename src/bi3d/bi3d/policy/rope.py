"""3D rotary position encoding: attention scores depend only on relative xyz positions.

The head dimension is split in three equal parts (x, y, z); each part is a set of 2D
rotation pairs whose angles are ``coordinate * 2π / wavelength`` with log-spaced
wavelengths. Rotating queries and keys by their own positions makes ``q·k`` a function of
``p_q - p_k`` (RoPE, Su et al. 2021), as in 3D Diffuser Actor.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn


class RotaryPositionEncoding3D(nn.Module):
    def __init__(self, head_dim: int, min_wavelength: float, max_wavelength: float) -> None:
        super().__init__()
        if head_dim % 6:
            raise ValueError(f"3D RoPE needs head_dim divisible by 6, got {head_dim}")
        pairs = head_dim // 6
        wavelengths = torch.logspace(math.log10(min_wavelength), math.log10(max_wavelength), pairs)
        self.register_buffer("freqs", 2 * math.pi / wavelengths, persistent=False)

    def forward(self, positions: Tensor) -> tuple[Tensor, Tensor]:
        """positions (B, L, 3) metres -> (cos, sin), each (B, 1, L, head_dim / 2)."""
        angles = positions.unsqueeze(-1) * self.freqs  # (B, L, 3, pairs)
        angles = angles.flatten(-2).unsqueeze(1)
        return angles.cos(), angles.sin()


def apply_rotary(x: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
    """Rotate interleaved pairs of x (B, H, L, D) by the angles in cos/sin (B, 1, L, D/2)."""
    x1, x2 = x[..., 0::2], x[..., 1::2]
    out = torch.stack([x1 * cos - x2 * sin, x1 * sin + x2 * cos], dim=-1)
    return out.flatten(-2)
