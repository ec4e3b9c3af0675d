"""The flows' transformer block: adaLN-Zero self-attention, cross-attention, MLP.

`lato2.nn.layers.Block` has no cross-attention slot, so this block reuses its `Attention` and
`MLP` in the TRELLIS order: modulated self-attention (masks, 3D RoPE, QK-RMSNorm) ->
cross-attention to the context (affine LayerNorm on the tokens, no modulation) -> modulated
MLP. Shift/scale/gate come from the conditioning vector through one zero-initialised linear
layer, and the cross-attention's output projection is zero-initialised too, so a fresh block
is exactly the identity and a deep stack starts stable.

``logit_scale`` (the flows' ``qk_logit_scale``) gives QK-norm attention a learned temperature
(`lato2.nn.layers.logit_scale_param`); None is plain QK-norm, whose logits stay below
sqrt(head_dim). In trained flows neither it nor dropping the adaLN shift kept the tokens
apart: they learn to use attention as a mean pool (docs/experiments.md).
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn

from lato2.nn.cross import CrossAttention
from lato2.nn.layers import MLP, Attention, RopeAngles, zero_init
from lato2.nn.masks import AttnMask, KeyPaddingMask


class FlowBlock(nn.Module):
    def __init__(
        self,
        dim: int,
        heads: int,
        cond_dim: int,
        context_dim: int | None = None,
        mlp_ratio: float = 4.0,
        qk_norm: bool = True,
        logit_scale: float | None = None,
    ) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, elementwise_affine=False)
        self.norm2 = nn.LayerNorm(dim)
        self.norm3 = nn.LayerNorm(dim, elementwise_affine=False)
        self.attn = Attention(dim, heads, qk_norm, logit_scale)
        self.cross = CrossAttention(dim, heads, context_dim, qk_norm, logit_scale)
        self.mlp = MLP(dim, int(dim * mlp_ratio))
        self.ada = zero_init(nn.Linear(cond_dim, 6 * dim))
        zero_init(self.cross.out)

    def forward(
        self,
        x: Tensor,
        cond: Tensor,
        context: Tensor,
        mask: AttnMask | None = None,
        context_mask: KeyPaddingMask | None = None,
        rope: RopeAngles | None = None,
        max_dense_n: int = 4096,
    ) -> Tensor:
        """``x [B,N,D]``, ``cond [B,cond_dim]``, ``context [B,M,Dc]``; ``mask`` for the
        self-attention, ``context_mask`` for the context's padding."""
        sh1, sc1, g1, sh2, sc2, g2 = self.ada(F.silu(cond))[:, None].chunk(6, dim=-1)
        h = self.norm1(x) * (1 + sc1) + sh1
        x = x + g1 * self.attn(h, mask, rope, max_dense_n)
        x = x + self.cross(self.norm2(x), context, context_mask, max_dense_n)
        return x + g2 * self.mlp(self.norm3(x) * (1 + sc2) + sh2)
