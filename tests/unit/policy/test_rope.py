import torch

from bi3d.policy.layers import Attention
from bi3d.policy.rope import RotaryPositionEncoding3D


def test_attention_depends_only_on_relative_positions():
    torch.manual_seed(0)
    rope = RotaryPositionEncoding3D(30, 0.02, 4.0).double()
    attn = Attention(60, 2).double()
    x = torch.randn(2, 5, 60, dtype=torch.float64)
    ctx = torch.randn(2, 40, 60, dtype=torch.float64)
    xp = torch.rand(2, 5, 3, dtype=torch.float64)
    cp = torch.rand(2, 40, 3, dtype=torch.float64)

    def run(shift):
        return attn(x, ctx, rope(xp + shift), rope(cp + shift))

    base = run(0.0)
    shifted = run(torch.tensor([0.37, -1.2, 2.5], dtype=torch.float64))
    torch.testing.assert_close(base, shifted, atol=1e-10, rtol=0)
    # ...but moving only the queries changes the result: positions are actually used.
    moved = attn(x, ctx, rope(xp + 0.1), rope(cp))
    assert (moved - base).abs().max() > 1e-3


def test_rotary_preserves_norm():
    from bi3d.policy.rope import apply_rotary

    rope = RotaryPositionEncoding3D(12, 0.02, 4.0)
    q = torch.randn(1, 2, 7, 12)
    out = apply_rotary(q, *rope(torch.randn(1, 7, 3)))
    torch.testing.assert_close(out.norm(dim=-1), q.norm(dim=-1))
