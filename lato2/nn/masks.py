"""Attention masks that can be built one block of query rows at a time.

A dense ``[B,1,N,N]`` bool mask costs N^2 bytes per mesh (4 GiB at N=64K). These objects hand
out only the rows a query chunk needs, so `lato2.nn.layers.attend` keeps memory bounded
for large N. Convention: True = may attend (the `torch.nn.functional.scaled_dot_product_attention`
bool convention).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch
from torch import Tensor


class AttnMask(ABC):
    """Rows ``r0:r1`` of a ``[B,1,N,N]`` bool mask, possibly broadcastable along queries."""

    @abstractmethod
    def rows(self, r0: int, r1: int) -> Tensor: ...

    def masked_sum(self, values: Tensor, chunk: int = 4096) -> Tensor:
        """``out[b,i] = sum_j mask[b,i,j] values[b,j]`` for ``values [B,N,C]``.

        This is attention with constant, unnormalised scores. A bool mask counts a duplicated
        edge once. Query rows go in blocks of ``chunk``, so memory stays bounded."""
        n = values.shape[1]
        parts = []
        for r0 in range(0, n, chunk):
            m = self.rows(r0, min(n, r0 + chunk))[:, 0].to(values.dtype)  # [B|1, R, N]
            parts.append(m @ values)
        return torch.cat(parts, 1)


class KeyPaddingMask(AttnMask):
    """Every query may attend to every valid key (padding keys are hidden)."""

    def __init__(self, valid: Tensor) -> None:
        if valid.dtype != torch.bool or valid.dim() != 2:
            raise ValueError("valid must be a [B,N] bool tensor")
        self.valid = valid

    def rows(self, r0: int, r1: int) -> Tensor:
        return self.valid[:, None, None, :]  # broadcast over the query rows


class AdjacencyMask(AttnMask):
    """Mask ``A ∪ I`` of paper eq. 4: vertex i sees itself and its mesh neighbours only.

    ``edges`` is ``[E,3]`` int64 rows ``(batch, i, j)``, undirected (either order; duplicates
    are harmless). The diagonal is always allowed, so padding rows never become all-masked
    (which would make SDPA return NaN) and padding keys are never seen by real vertices.
    """

    def __init__(self, edges: Tensor, batch: int, n: int) -> None:
        if edges.dim() != 2 or edges.shape[1] != 3:
            raise ValueError("edges must be [E,3] rows (batch, i, j)")
        directed = torch.cat([edges, edges[:, [0, 2, 1]]]).long()
        order = torch.argsort(directed[:, 1], stable=True)
        self.directed = directed[order]  # sorted by source vertex
        self.src = self.directed[:, 1].contiguous()
        self.batch, self.n = batch, n
        self.device = edges.device

    def rows(self, r0: int, r1: int) -> Tensor:
        lo = int(torch.searchsorted(self.src, r0))
        hi = int(torch.searchsorted(self.src, r1))
        m = torch.zeros(self.batch, 1, r1 - r0, self.n, dtype=torch.bool, device=self.device)
        r = torch.arange(r1 - r0, device=self.device)
        m[:, 0, r, r + r0] = True
        e = self.directed[lo:hi]
        m[e[:, 0], 0, e[:, 1] - r0, e[:, 2]] = True
        return m


class NeighbourMask(AttnMask):
    """Each query attends to its own ``K`` listed keys only: ``idx [B,N,K]`` (key positions in
    its mesh) with ``ok [B,N,K]`` marking real ones. `lato2.nn.layers.attend` then gathers
    those K keys instead of scoring all N, so attention costs O(N K), not O(N^2): the
    kNN attention of point transformers, for a flow over large vertex sets."""

    def __init__(self, idx: Tensor, ok: Tensor) -> None:
        if idx.dim() != 3 or ok.shape != idx.shape or ok.dtype != torch.bool:
            raise ValueError("idx must be [B,N,K] and ok a bool tensor of the same shape")
        self.idx, self.ok = idx.long(), ok

    def rows(self, r0: int, r1: int) -> Tensor:
        b, n, _ = self.idx.shape
        m = torch.zeros(b, 1, r1 - r0, n, dtype=torch.bool, device=self.idx.device)
        bi = torch.arange(b, device=m.device)[:, None, None].expand(-1, r1 - r0, self.idx.shape[2])
        qi = torch.arange(r1 - r0, device=m.device)[None, :, None].expand_as(bi)
        keep = self.ok[:, r0:r1]
        m[bi[keep], 0, qi[keep], self.idx[:, r0:r1][keep]] = True
        return m

    @classmethod
    def knn(cls, x: Tensor, valid: Tensor, k: int, chunk: int = 2048) -> NeighbourMask:
        """Each valid point's ``k`` nearest valid points of its mesh, itself included (by
        brute force in row chunks, memory ``chunk x N``). Ties break by index (topk on a
        fixed input is deterministic); padding rows keep only themselves."""
        b, n, _ = x.shape
        k = max(1, min(k, n))
        idx = torch.zeros(b, n, k, dtype=torch.long, device=x.device)
        dist = torch.empty(b, n, k, device=x.device)
        xf = x.detach().float()
        for r0 in range(0, n, chunk):
            r1 = min(n, r0 + chunk)
            d = torch.cdist(xf[:, r0:r1], xf)
            d.masked_fill_(~valid[:, None, :], float("inf"))
            rows = torch.arange(r0, r1, device=x.device)
            d[:, rows - r0, rows] = -1.0  # oneself first, even at a duplicate position
            dist[:, r0:r1], idx[:, r0:r1] = d.topk(k, dim=2, largest=False)
        ok = torch.isfinite(dist) & valid[:, :, None]
        ok[..., 0] = True  # every row sees itself, so no row is empty
        return cls(idx, ok)
