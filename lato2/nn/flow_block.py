"""The flows' transformer block: adaLN-Zero self-attention, cross-attention, MLP.

`lato2.nn.layers.Block` has no cross-attention slot, so this block reuses its `Attention` and
`MLP` in the TRELLIS order: modulated self-attention (masks, 3D RoPE, QK-RMSNorm) ->
cross-attention to the context (affine LayerNorm on the tokens, no modulation) -> modulated
MLP. Scale and gate come from the conditioning vector through one zero-initialised linear
layer, and the cross-attention's output projection is zero-initialised too, so a fresh block
is exactly the identity and a deep stack starts stable.

No adaLN shift, unlike DiT: a shift is the same vector for every token of a sample, and in a
trained T-Flow it grew to several times the normed token, so the attention and MLP inputs were
mostly that vector and every token came out alike (docs/experiments.md). A per-channel scale
keeps each token's share of its own input.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn

from lato2.nn.cross import CrossAttention
from lato2.nn.layers import MLP, Attention, Rope3D, RopeAngles
from lato2.nn.masks import AttnMask, KeyPaddingMask

QK_LOGIT_SCALE = 10.0
"""The starting logit of an aligned query and key under QK-norm (`logit_scale_param`): e^10
against ~1 for an unrelated key lets a token attend to a few of thousands. Without it a
trained T-Flow's self-attention returned the same vector to every vertex
(docs/experiments.md)."""


class FlowBlock(nn.Module):
    def __init__(
        self,
        dim: int,
        heads: int,
        cond_dim: int,
        context_dim: int | None = None,
        mlp_ratio: float = 4.0,
        qk_norm: bool = True,
    ) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, elementwise_affine=False)
        self.norm2 = nn.LayerNorm(dim)
        self.norm3 = nn.LayerNorm(dim, elementwise_affine=False)
        scale = QK_LOGIT_SCALE if qk_norm else None
        self.attn = Attention(dim, heads, qk_norm, scale)
        self.cross = CrossAttention(dim, heads, context_dim, qk_norm, scale)
        self.mlp = MLP(dim, int(dim * mlp_ratio))
        self.ada = nn.Linear(cond_dim, 4 * dim)
        for layer in (self.ada, self.cross.out):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def forward(
        self,
        x: Tensor,
        cond: Tensor,
        context: Tensor,
        mask: AttnMask | None = None,
        context_mask: KeyPaddingMask | None = None,
        rope: Rope3D | None = None,
        rope_cs: RopeAngles | None = None,
        max_dense_n: int = 4096,
    ) -> Tensor:
        """``x [B,N,D]``, ``cond [B,cond_dim]``, ``context [B,M,Dc]``; ``mask`` for the
        self-attention, ``context_mask`` for the context's padding."""
        sc1, g1, sc2, g2 = self.ada(F.silu(cond))[:, None].chunk(4, dim=-1)
        x = x + g1 * self.attn(self.norm1(x) * (1 + sc1), mask, rope, rope_cs, max_dense_n)
        x = x + self.cross(self.norm2(x), context, context_mask, max_dense_n)
        return x + g2 * self.mlp(self.norm3(x) * (1 + sc2))
