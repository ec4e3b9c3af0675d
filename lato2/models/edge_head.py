"""Pairwise edge classifier of paper eq. 5, with the first layer factorised.

``logit(i,j) = (f(h_i ⊕ h_j) + f(h_j ⊕ h_i)) / 2`` where f is an MLP. Its first layer
``W[h_i; h_j] + b = A h_i + B h_j + b`` is split, so ``P = A h + b`` and ``Q = B h`` are
computed once per vertex and a pair costs an add plus the small remaining layers.
The activation is ReLU: it runs in place, which matters when all N^2/2 pairs are scored.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

_BLOCK_FLOATS = 1 << 18  # pre-activation block for all-pairs scoring: ~1 MiB, cache-sized


class EdgeHead(nn.Module):
    def __init__(self, dim: int, hidden: int = 256, depth: int = 1) -> None:
        super().__init__()
        self.in_dim = dim
        self.proj_i = nn.Linear(dim, hidden)  # A (and the bias b)
        self.proj_j = nn.Linear(dim, hidden, bias=False)  # B
        self.hidden = nn.ModuleList(nn.Linear(hidden, hidden) for _ in range(depth - 1))
        self.out = nn.Linear(hidden, 1)

    def project(self, h: Tensor) -> tuple[Tensor, Tensor]:
        """Per-vertex halves of the first layer: ``(A h + b, B h)``."""
        return self.proj_i(h), self.proj_j(h)

    def score(self, s: Tensor) -> Tensor:
        """The layers after the first, on pre-activations ``s = A h_i + B h_j + b``."""
        x = F.relu(s)
        for layer in self.hidden:
            x = F.relu(layer(x))
        return self.out(x).squeeze(-1)

    def _score_inplace(self, s: Tensor) -> Tensor:
        """`score`, consuming the buffer ``s`` (no allocation for the widest tensor)."""
        x = s.clamp_(min=0)
        for layer in self.hidden:
            x = F.relu(layer(x))
        return F.linear(x, self.out.weight, self.out.bias).squeeze(-1)

    def grid_logits(self, p_rows: Tensor, q_rows: Tensor, p_cols: Tensor, q_cols: Tensor) -> Tensor:
        """Symmetric logits ``[R,C]`` of every (row, col) vertex combination.

        Column blocks keep the ``[r, c, hidden]`` pre-activation in cache and reuse one
        buffer; this is what makes all-pairs decoding memory-bound rather than GEMM-bound.
        """
        r, c, k = p_rows.shape[0], p_cols.shape[0], p_rows.shape[1]
        rs = min(r, 16)
        cs = max(1, _BLOCK_FLOATS // (k * rs))
        out = p_rows.new_empty(r, c)
        buf = p_rows.new_empty(rs, min(cs, c), k)
        for r0 in range(0, r, rs):
            r1 = min(r, r0 + rs)
            pr, qr = p_rows[r0:r1, None], q_rows[r0:r1, None]
            for c0 in range(0, c, cs):
                c1 = min(c, c0 + cs)
                blk = buf[: r1 - r0, : c1 - c0]
                torch.add(pr, q_cols[None, c0:c1], out=blk)
                ij = self._score_inplace(blk)
                torch.add(qr, p_cols[None, c0:c1], out=blk)
                out[r0:r1, c0:c1] = 0.5 * (ij + self._score_inplace(blk))
        return out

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
