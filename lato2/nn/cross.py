"""Cross-attention from tokens to a set of context tokens (shared by both flows).

Queries come from the tokens, keys and values from the context; a `KeyPaddingMask` on the
context hides padding (contexts of different length in one batch). Optional RMSNorm on
queries and keys, as in self-attention: the logits stay bounded whatever the context's scale.
No RoPE: the context carries its own position code.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lato2.nn.layers import attend, qk_layers, scaled_queries, split_heads
from lato2.nn.masks import KeyPaddingMask


class CrossAttention(nn.Module):
    def __init__(
        self,
        dim: int,
        heads: int,
        context_dim: int | None = None,
        qk_norm: bool = False,
        logit_scale: float | None = None,
    ) -> None:
        super().__init__()
        self.heads, self.head_dim = heads, split_heads(dim, heads)
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(context_dim or dim, 2 * dim)
        self.out = nn.Linear(dim, dim)
        self.q_norm, self.k_norm, self.log_scale = qk_layers(dim, heads, qk_norm, logit_scale)

    def forward(
        self,
        x: Tensor,
        context: Tensor,
        context_mask: KeyPaddingMask | None = None,
        max_dense_n: int = 4096,
    ) -> Tensor:
        """``x [B,N,D]``, ``context [B,M,Dc]``; ``context_mask`` hides padding context rows."""
        b, n, _ = x.shape
        m = context.shape[1]
        q = self.q(x).view(b, n, self.heads, self.head_dim).transpose(1, 2)
        k, v = self.kv(context).view(b, m, 2, self.heads, self.head_dim).permute(2, 0, 3, 1, 4)
        q = scaled_queries(self.q_norm(q), self.log_scale)
        o = attend(q, self.k_norm(k), v, context_mask, max_dense_n)
        return self.out(o.transpose(1, 2).reshape(b, n, -1))


def null_context(
    null: Tensor, tokens: Tensor | None, drop: Tensor | None, batch: int
) -> tuple[Tensor, KeyPaddingMask | None]:
    """Context tokens ``[B,1+T,D]`` and their mask for a condition dropped per sample (CFG,
    editing): row 0 is the learned ``null`` token ``[1,1,D]``, visible only to the dropped
    samples, which see nothing else; the others see only ``tokens [B,T,D]``. No tokens (or
    all dropped): the null token alone; none dropped: the tokens alone, no mask."""
    nul = null.expand(batch, 1, -1)
    if tokens is None or (drop is not None and bool(drop.all())):
        return nul, None
    if drop is None or not bool(drop.any()):
        return tokens, None
    keep = ~drop[:, None]
    visible = torch.cat([drop[:, None], keep.expand(-1, tokens.shape[1])], dim=1)
    return torch.cat([nul.to(tokens.dtype), tokens], dim=1), KeyPaddingMask(visible)
