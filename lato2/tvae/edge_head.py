"""Pairwise edge classifier of paper eq. 5, with the first layer factorised.

``logit(i,j) = (f(h_i ⊕ h_j) + f(h_j ⊕ h_i)) / 2`` where f is an MLP. Its first layer
``W[h_i; h_j] + b = A h_i + B h_j + b`` is split, so ``P = A h + b`` and ``Q = B h`` are
computed once per vertex and a pair costs an add plus the small remaining layers.

``rank > 0`` adds a symmetric bilinear term ``<U h_i, V h_j> + <V h_i, U h_j>`` (not in the
paper). The additive first layer has no multiplicative pair interaction; a small model then
cannot test "is x_j - x_i one of the offsets my latent encodes", while a dot product of
per-vertex (RoPE-like, position-modulated) features can. All-pairs it is one GEMM per block.
The projections carry it in their last ``rank`` columns: ``P = [A h + b | U h]``,
``Q = [B h | V h]``, so row slices of P and Q keep working as before.
The activation is ReLU: it runs in place, which matters when all N^2/2 pairs are scored.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

_BLOCK_FLOATS = 1 << 18  # pre-activation block for all-pairs scoring: ~1 MiB, cache-sized


class EdgeHead(nn.Module):
    def __init__(self, dim: int, hidden: int = 256, depth: int = 1, rank: int = 0) -> None:
        super().__init__()
        self.in_dim, self.width, self.rank = dim, hidden, rank
        self.proj_i = nn.Linear(dim, hidden + rank)  # A | U (the bias b on A only)
        self.proj_j = nn.Linear(dim, hidden + rank, bias=False)  # B | V
        self.hidden = nn.ModuleList(nn.Linear(hidden, hidden) for _ in range(depth - 1))
        self.out = nn.Linear(hidden, 1)

    def project(self, h: Tensor) -> tuple[Tensor, Tensor]:
        """Per-vertex halves of the first layer: ``(A h + b | U h, B h | V h)``."""
        return self.proj_i(h), self.proj_j(h)

    def _bilinear(self, pa: Tensor, qa: Tensor, pb: Tensor, qb: Tensor) -> Tensor:
        """``<U h_a, V h_b> + <V h_a, U h_b>`` of matched rows (0 when rank is 0)."""
        w = self.width
        return (pa[:, w:] * qb[:, w:]).sum(-1) + (qa[:, w:] * pb[:, w:]).sum(-1)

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
        w = self.width
        r, c, k = p_rows.shape[0], p_cols.shape[0], w
        rs = min(r, 16)
        cs = max(1, _BLOCK_FLOATS // (k * rs))
        out = p_rows.new_empty(r, c)
        buf = p_rows.new_empty(rs, min(cs, c), k)
        for r0 in range(0, r, rs):
            r1 = min(r, r0 + rs)
            pr, qr = p_rows[r0:r1, None, :w], q_rows[r0:r1, None, :w]
            for c0 in range(0, c, cs):
                c1 = min(c, c0 + cs)
                blk = buf[: r1 - r0, : c1 - c0]
                torch.add(pr, q_cols[None, c0:c1, :w], out=blk)
                ij = self._score_inplace(blk)
                torch.add(qr, p_cols[None, c0:c1, :w], out=blk)
                out[r0:r1, c0:c1] = 0.5 * (ij + self._score_inplace(blk))
        if self.rank:
            out += p_rows[:, w:] @ q_cols[:, w:].T + q_rows[:, w:] @ p_cols[:, w:].T
        return out

    def pair_logits(self, p: Tensor, q: Tensor, a: Tensor, b: Tensor) -> Tensor:
        """Logits of pairs (a, b) given flat projections ``p, q`` of shape ``[T,hidden+rank]``."""
        pa, qa, pb, qb = p[a], q[a], p[b], q[b]
        w, m = self.width, a.shape[0]
        both = self.score(torch.cat([pa[:, :w] + qb[:, :w], pb[:, :w] + qa[:, :w]]))
        mlp = 0.5 * (both[:m] + both[m:])
        return mlp + self._bilinear(pa, qa, pb, qb) if self.rank else mlp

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
        k, wi, wj, bias = self.width, self.proj_i.weight, self.proj_j.weight, self.proj_i.bias
        w = torch.cat([wi[:k], wj[:k]], dim=1)
        both = torch.cat([torch.cat([h[a], h[b]], -1), torch.cat([h[b], h[a]], -1)])
        out = self.score(F.linear(both, w, bias[:k]))
        m = a.shape[0]
        mlp = 0.5 * (out[:m] + out[m:])
        if not self.rank:
            return mlp
        u_a, u_b = F.linear(h[a], wi[k:], bias[k:]), F.linear(h[b], wi[k:], bias[k:])
        v_a, v_b = F.linear(h[a], wj[k:]), F.linear(h[b], wj[k:])
        return mlp + (u_a * v_b).sum(-1) + (v_a * u_b).sum(-1)
