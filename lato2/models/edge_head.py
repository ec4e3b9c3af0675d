"""Pairwise edge classifier of paper eq. 5, with the first layer factorised.

``logit(i,j) = (f(h_i ⊕ h_j) + f(h_j ⊕ h_i)) / 2`` where f is an MLP. Its first layer
``W[h_i; h_j] + b = A h_i + B h_j + b`` is split, so ``P = A h + b`` and ``Q = B h`` are
computed once per vertex and a pair costs an add plus the small remaining layers.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn


class EdgeHead(nn.Module):
    def __init__(self, dim: int, hidden: int = 256, depth: int = 1) -> None:
        super().__init__()
        self.proj_i = nn.Linear(dim, hidden)  # A (and the bias b)
        self.proj_j = nn.Linear(dim, hidden, bias=False)  # B
        self.hidden = nn.ModuleList(nn.Linear(hidden, hidden) for _ in range(depth - 1))
        self.out = nn.Linear(hidden, 1)

    def project(self, h: Tensor) -> tuple[Tensor, Tensor]:
        """Per-vertex halves of the first layer: ``(A h + b, B h)``."""
        return self.proj_i(h), self.proj_j(h)

    def score(self, s: Tensor) -> Tensor:
        """The layers after the first, on pre-activations ``s = A h_i + B h_j + b``."""
        x = F.gelu(s)
        for layer in self.hidden:
            x = F.gelu(layer(x))
        return self.out(x).squeeze(-1)

    def pair_logits(self, p: Tensor, q: Tensor, a: Tensor, b: Tensor) -> Tensor:
        """Logits of pairs (a, b) given flat projections ``p, q`` of shape ``[T,hidden]``."""
        both = self.score(torch.cat([p[a] + q[b], p[b] + q[a]]))
        m = a.shape[0]
        return 0.5 * (both[:m] + both[m:])

    def forward(self, h: Tensor, pairs: Tensor) -> Tensor:
        """Logits ``[M]`` for ``pairs [M,3]`` rows ``(batch, i, j)`` over ``h [B,N,D]``.

        Pairs are canonicalised (i<j) and deduplicated before scoring, so (i,j) and (j,i)
        read the very same number: the symmetry is exact, not up to rounding.
        """
        if pairs.dim() != 2 or pairs.shape[1] != 3:
            raise ValueError("pairs must be [M,3] rows (batch, i, j)")
        n = h.shape[1]
        lo = torch.minimum(pairs[:, 1], pairs[:, 2])
        hi = torch.maximum(pairs[:, 1], pairs[:, 2])
        keys, inverse = torch.unique((pairs[:, 0] * n + lo) * n + hi, return_inverse=True)
        base = keys // (n * n) * n
        p, q = self.project(h.reshape(-1, h.shape[-1]))
        return self.pair_logits(p, q, base + keys // n % n, base + keys % n)[inverse]

    def naive_logits(self, h: Tensor, a: Tensor, b: Tensor) -> Tensor:
        """Reference without the factorisation: concatenate, then the full MLP, both orders.

        Same weights and same maths as `pair_logits`; used by tests and bench_pairs.py.
        """
        w = torch.cat([self.proj_i.weight, self.proj_j.weight], dim=1)
        both = torch.cat([torch.cat([h[a], h[b]], -1), torch.cat([h[b], h[a]], -1)])
        out = self.score(F.linear(both, w, self.proj_i.bias))
        m = a.shape[0]
        return 0.5 * (out[:m] + out[m:])
