"""How much of a transformer's token states is the token's own, rather than its sample's.

A flow over a set (cells of S, vertices of a mesh) must keep each token's identity through
its blocks: a velocity per token needs a state per token. ``token_share`` is the part of the
states' second moment that lies in each token's deviation from its sample's mean token,
``sum_i |x_i - mean_j x_j|^2 / sum_i |x_i|^2``: 1 when the tokens have zero mean, 0 when
every token holds the same vector. `block_token_shares` reads it after each block.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import Tensor, nn


def token_mean(x: Tensor, valid: Tensor) -> Tensor:
    """``[B,1,D]``: each sample's mean token over its ``valid [B,N]`` rows of ``x [B,N,D]``."""
    w = valid.to(x.dtype)[..., None]
    return (x * w).sum(1, keepdim=True) / w.sum(1, keepdim=True).clamp_min(1.0)


@torch.no_grad()
def token_share(x: Tensor, valid: Tensor | None = None) -> float:
    """Mean over samples of the per-token share of ``x [B,N,D]`` over its ``valid [B,N]``
    rows (all rows if None)."""
    x = x.float()
    w = torch.ones(x.shape[:2], device=x.device) if valid is None else valid.float()
    dev = ((x - token_mean(x, w)).pow(2).sum(-1) * w).sum(1)
    tot = (x.pow(2).sum(-1) * w).sum(1).clamp_min(1e-12)
    return float((dev / tot).mean())


@torch.no_grad()
def block_token_shares(
    blocks: Sequence[nn.Module], run: Callable[[], object], valid: Tensor | None = None
) -> list[float]:
    """`token_share` of the output of each of ``blocks`` (in order) during ``run()``, one
    forward pass of the model that holds them, with ``valid [B,N]`` its real rows."""
    states: list[Tensor] = []
    hooks = [b.register_forward_hook(lambda _m, _i, out: states.append(out)) for b in blocks]
    try:
        run()
    finally:
        for h in hooks:
            h.remove()
    return [token_share(s, valid) for s in states]
