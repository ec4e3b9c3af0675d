"""Position-only features of each vertex's candidate pairs, for the sketch parametrisation.

Which of a vertex's nearest candidates it connects to is mostly a question of local geometry,
which a small transformer learns slowly from absolute positions: at CPU scale a first
sketch-parametrised T-Flow with only the states ``h_i, h_j`` and positions in its pair head
stayed at the prior's BCE for 100 steps (docs/experiments.md). These features hand it the
classical cues directly, per candidate ``j`` (the k-th nearest of ``i``):
- the offset ``(x_j - x_i)`` and its length in units of i's local spacing;
- the rank ``k / K``;
- the Gabriel test: how many of i's other candidates lie inside the sphere with diameter
  ``ij`` (0 for a Gabriel edge; any point inside it is nearer to i than j is, so it is
  among i's earlier candidates and the count is exact), as ``log1p``, and the smallest
  distance of one of them to the sphere's centre, over its radius.
All come from the binned positions that the T-VAE sees, without gradients.
"""

from __future__ import annotations

import torch
from torch import Tensor

NUM_PAIR_FEATURES = 7


@torch.no_grad()
def pair_features(x: Tensor, nbr: Tensor, ok: Tensor, spacing: Tensor, chunk: int = 1024) -> Tensor:
    """``[B,N,K,7]`` for positions ``x [B,N,3]``, candidates ``nbr [B,N,K]`` (``ok`` marks
    real ones) and each vertex's spacing ``[B,N]`` (absolute units)."""
    b, n, k = nbr.shape
    out = x.new_zeros(b, n, k, NUM_PAIR_FEATURES)
    rank = torch.arange(k, device=x.device, dtype=x.dtype) / max(k, 1)
    for r0 in range(0, n, chunk):
        r1 = min(n, r0 + chunk)
        nb = nbr[:, r0:r1]
        cand = torch.gather(x, 1, nb.reshape(b, -1, 1).expand(-1, -1, 3)).reshape(*nb.shape, 3)
        off = cand - x[:, r0:r1, None]  # [B,R,K,3]
        off = off / spacing[:, r0:r1, None, None].clamp_min(1e-9)
        length = off.norm(dim=-1)  # [B,R,K]
        mid, radius = 0.5 * off, 0.5 * length
        d = torch.cdist(mid.reshape(-1, k, 3), off.reshape(-1, k, 3)).reshape(b, r1 - r0, k, k)
        d = d.masked_fill(~ok[:, r0:r1, None, :], float("inf"))  # padding candidates
        d.diagonal(dim1=-2, dim2=-1).fill_(float("inf"))  # not j itself
        ratio = d / radius[..., None].clamp_min(1e-9)
        inside = (ratio < 1.0).sum(-1).to(x.dtype)
        nearest = ratio.min(-1).values.clamp(max=4.0)
        out[:, r0:r1] = torch.cat(
            [off, length[..., None], rank.expand_as(length)[..., None],
             inside.log1p()[..., None], nearest[..., None]],
            dim=-1,
        )  # fmt: skip
    return out * ok[..., None]
