"""Transformer pieces shared by the T-VAE and the flows.

Kept generic on purpose: `Block` takes any `AttnMask`, an optional 3D RoPE and an optional
conditioning vector (adaLN, zero-initialised so a conditioned block starts as the identity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lato2.nn.masks import AttnMask, NeighbourMask


@dataclass(frozen=True)
class RopeAngles:
    """The rotation of one batch's positions (`Rope3D.angles`): cos, sin ``[B,1,N,3,half]``.
    Computed once per forward pass and applied to every block's queries and keys."""

    cos: Tensor
    sin: Tensor

    def rotate(self, x: Tensor) -> Tensor:
        """``x [B,H,N,D]`` with each axis's slice of the first ``6 * half`` channels rotated
        by its angle; the rest pass through."""
        half = self.cos.shape[-1]
        n_rot = 6 * half
        xr = x[..., :n_rot].unflatten(-1, (3, 2, half))
        x1, x2 = xr[..., 0, :], xr[..., 1, :]
        c, s = self.cos, self.sin
        rot = torch.stack([x1 * c - x2 * s, x1 * s + x2 * c], dim=-2)
        return torch.cat([rot.flatten(-3).to(x.dtype), x[..., n_rot:]], dim=-1)


class FourierEmbed(nn.Module):
    """``[x, sin(f_k x), cos(f_k x)]`` per axis for x in [-1,1], then a linear layer.

    ``width`` sinusoids in all (a multiple of 6: 3 axes x sin/cos x F frequencies). The
    frequencies are ``pi * 2^e`` with e log-spaced over ``[0, max_log2]``; with
    ``F == max_log2 + 1`` they are exactly the integer octaves ``2^k pi``.
    """

    def __init__(self, width: int, out_dim: int, max_log2: float) -> None:
        super().__init__()
        if width < 6 or width % 6:
            raise ValueError(f"fourier width must be a positive multiple of 6, got {width}")
        n = width // 6
        expo = torch.linspace(0.0, max_log2, n) if n > 1 else torch.zeros(1)
        self.register_buffer("freqs", math.pi * torch.pow(2.0, expo), persistent=False)
        self.proj = nn.Linear(3 + width, out_dim)

    def forward(self, x: Tensor) -> Tensor:
        ang = (x[..., None] * self.freqs).flatten(-2)  # [..., 3F]
        return self.proj(torch.cat([x, ang.sin(), ang.cos()], dim=-1))


class Rope3D(nn.Module):
    """Rotary embedding on integer 3D positions: each axis rotates its own slice of a head.

    A head of size D rotates ``3 * 2 * (D // 6)`` channels; the rest pass through. q.k then
    depends on position differences only, so attention stays permutation-equivariant.
    """

    def __init__(self, head_dim: int, base: float = 10000.0) -> None:
        super().__init__()
        half = head_dim // 6
        if half < 1:
            raise ValueError(f"3D RoPE needs head_dim >= 6, got {head_dim}")
        self.half = half
        inv = 1.0 / base ** (torch.arange(half, dtype=torch.float32) / half)
        self.register_buffer("inv_freq", inv, persistent=False)

    def angles(self, pos: Tensor) -> RopeAngles:
        """The rotation for integer positions ``[B,N,3]``."""
        ang = pos.to(self.inv_freq.dtype)[..., None] * self.inv_freq
        return RopeAngles(ang.cos()[:, None], ang.sin()[:, None])


def attend(q: Tensor, k: Tensor, v: Tensor, mask: AttnMask | None, max_dense_n: int) -> Tensor:
    """SDPA over ``[B,H,N,D]``; above ``max_dense_n`` tokens, query rows go in chunks so the
    mask never exceeds ``max_dense_n^2`` entries per mesh and head-group. A `NeighbourMask`
    takes the gathered O(N K) path (`neighbour_attend`)."""
    if isinstance(mask, NeighbourMask):
        return neighbour_attend(q, k, v, mask)
    n = q.shape[-2]
    if n <= max_dense_n:
        m = mask.rows(0, n) if mask is not None else None
        return F.scaled_dot_product_attention(q, k, v, attn_mask=m)
    step = max(1, max_dense_n * max_dense_n // n)
    outs = []
    for r0 in range(0, n, step):
        r1 = min(n, r0 + step)
        m = mask.rows(r0, r1) if mask is not None else None
        outs.append(F.scaled_dot_product_attention(q[..., r0:r1, :], k, v, attn_mask=m))
    return torch.cat(outs, dim=-2)


def neighbour_attend(q: Tensor, k: Tensor, v: Tensor, mask: NeighbourMask) -> Tensor:
    """Attention of each query over its K listed keys. Keys and values are gathered with
    `index_select` (whose backward sums in a fixed order: see ARCHITECTURE.md), scores and
    mixing are batched matmuls."""
    b, h, n, d = q.shape
    kk = mask.idx.shape[2]
    flat = (mask.idx + torch.arange(b, device=q.device)[:, None, None] * n).reshape(-1)

    def gather(x: Tensor) -> Tensor:  # [B,H,N,D] -> [B,H,N,K,D]
        rows = x.transpose(1, 2).reshape(b * n, h * d).index_select(0, flat)
        return rows.view(b, n, kk, h, d).permute(0, 3, 1, 2, 4)

    kg, vg = gather(k), gather(v)
    scores = (q.unsqueeze(-2) @ kg.transpose(-1, -2)).squeeze(-2) / math.sqrt(d)  # [B,H,N,K]
    scores = scores.masked_fill(~mask.ok[:, None], float("-inf"))
    attn = torch.softmax(scores, dim=-1).nan_to_num(0.0)  # a query with no key gets 0
    return (attn.unsqueeze(-2) @ vg).squeeze(-2)


def logit_scale_param(
    heads: int, head_dim: int, qk_norm: bool, scale: float | None
) -> nn.Parameter | None:
    """A learnable per-head log-multiplier of the queries, set so that the logit of a query
    and a key of the same direction starts at ``scale`` (None: no multiplier).

    Why: with QK-RMSNorm alone a logit is ``sqrt(head_dim) cos(q, k)``, at most ~5 for a head
    of 24 channels. Over a thousand tokens such logits cannot single out a few: every token's
    attention is close to the mean of all values, so every token receives the same vector and
    the states lose their identity (a flow then predicts the same thing for every vertex). A
    QKNorm temperature (Henry et al., 2020) lets attention be sharp from the start."""
    if scale is None:
        return None
    if not qk_norm:
        raise ValueError("a logit scale needs qk_norm: it multiplies normalised queries")
    return nn.Parameter(torch.full((heads,), math.log(scale / math.sqrt(head_dim))))


def split_heads(dim: int, heads: int) -> int:
    """The channels per head of a ``dim``-wide attention; a width heads cannot share is an
    error at construction, not a reshape failure in the first forward."""
    if dim % heads:
        raise ValueError(f"width {dim} is not divisible by heads {heads}")
    return dim // heads


def qk_layers(
    dim: int, heads: int, qk_norm: bool, logit_scale: float | None
) -> tuple[nn.Module, nn.Module, nn.Parameter | None]:
    """The per-head query and key norms (RMSNorm with ``qk_norm``, else identities) and the
    `logit_scale_param` that self- and cross-attention apply alike."""
    head_dim = split_heads(dim, heads)
    q_norm = nn.RMSNorm(head_dim) if qk_norm else nn.Identity()
    k_norm = nn.RMSNorm(head_dim) if qk_norm else nn.Identity()
    return q_norm, k_norm, logit_scale_param(heads, head_dim, qk_norm, logit_scale)


def zero_init(layer: nn.Linear) -> nn.Linear:
    """``layer`` with weight and bias zeroed, in place: a residual branch or output head that
    starts at exactly 0 (adaLN-Zero, the flows' velocity heads)."""
    nn.init.zeros_(layer.weight)
    nn.init.zeros_(layer.bias)
    return layer


def scaled_queries(q: Tensor, log_scale: nn.Parameter | None) -> Tensor:
    """``q [B,H,N,d]`` times each head's learned multiplier (unchanged without one)."""
    return q if log_scale is None else q * log_scale.exp().to(q.dtype)[:, None, None]


class Attention(nn.Module):
    """Multi-head self-attention with optional QK-RMSNorm (and its learned logit scale,
    `logit_scale_param`) and 3D RoPE."""

    def __init__(
        self, dim: int, heads: int, qk_norm: bool = False, logit_scale: float | None = None
    ) -> None:
        super().__init__()
        self.heads, self.head_dim = heads, split_heads(dim, heads)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.out = nn.Linear(dim, dim)
        self.q_norm, self.k_norm, self.log_scale = qk_layers(dim, heads, qk_norm, logit_scale)

    def forward(
        self,
        x: Tensor,
        mask: AttnMask | None,
        rope: RopeAngles | None = None,
        max_dense_n: int = 4096,
    ) -> Tensor:
        b, n, _ = x.shape
        q, k, v = self.qkv(x).view(b, n, 3, self.heads, self.head_dim).permute(2, 0, 3, 1, 4)
        q, k = scaled_queries(self.q_norm(q), self.log_scale), self.k_norm(k)
        if rope is not None:
            q, k = rope.rotate(q), rope.rotate(k)
        o = attend(q, k, v, mask, max_dense_n)
        return self.out(o.transpose(1, 2).reshape(b, n, -1))


class MLP(nn.Module):
    def __init__(self, dim: int, hidden: int, out: int | None = None) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.fc2 = nn.Linear(hidden, out or dim)

    def forward(self, x: Tensor) -> Tensor:
        return self.fc2(F.gelu(self.fc1(x)))


class Block(nn.Module):
    """Pre-norm transformer block; with ``cond_dim`` it is an adaLN block (DiT style)."""

    def __init__(
        self,
        dim: int,
        heads: int,
        mlp_ratio: float = 4.0,
        qk_norm: bool = False,
        cond_dim: int | None = None,
    ) -> None:
        super().__init__()
        affine = cond_dim is None
        self.norm1 = nn.LayerNorm(dim, elementwise_affine=affine)
        self.norm2 = nn.LayerNorm(dim, elementwise_affine=affine)
        self.attn = Attention(dim, heads, qk_norm)
        self.mlp = MLP(dim, int(dim * mlp_ratio))
        self.ada: nn.Linear | None = None
        if cond_dim is not None:
            self.ada = zero_init(nn.Linear(cond_dim, 6 * dim))

    def forward(
        self,
        x: Tensor,
        mask: AttnMask | None,
        rope: RopeAngles | None = None,
        cond: Tensor | None = None,
        max_dense_n: int = 4096,
    ) -> Tensor:
        if self.ada is None:
            x = x + self.attn(self.norm1(x), mask, rope, max_dense_n)
            return x + self.mlp(self.norm2(x))
        if cond is None:
            raise ValueError("this block is conditioned (adaLN): pass cond [B,cond_dim]")
        sh1, sc1, g1, sh2, sc2, g2 = self.ada(F.silu(cond))[:, None].chunk(6, dim=-1)
        h = self.norm1(x) * (1 + sc1) + sh1
        x = x + g1 * self.attn(h, mask, rope, max_dense_n)
        return x + g2 * self.mlp(self.norm2(x) * (1 + sc2) + sh2)
