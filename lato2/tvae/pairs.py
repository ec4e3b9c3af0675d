"""Inference-time edge decoding: score vertex pairs in bounded-memory chunks.

``decode_all_pairs`` is the paper's default (every i<j). It works on row blocks of the
pair matrix, so no pair list is ever materialised and at most ``chunk_size`` pairs (times
the edge MLP width) are in memory at once. ``decode_knn`` scores only kNN candidate pairs;
`knn_recall` says how many true edges that candidate set can reach at all.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
from torch import Tensor

from lato2.topology.edges import canonical_edges
from lato2.tvae.edge_head import EdgeHead
from lato2.tvae.knn import knn_pairs, pair_keys


@dataclass(frozen=True)
class PairScores:
    edges: Tensor  # [E,2] int64, i<j, sorted: pairs with probability >= threshold
    probs: Tensor  # [E] float32
    num_scored: int  # pairs evaluated
    recall: float | None = None  # kNN mode with known true edges: reachable fraction


def _single(h: Tensor) -> Tensor:
    if h.dim() == 3 and h.shape[0] == 1:
        h = h[0]
    if h.dim() != 2:
        raise ValueError("pair decoding takes one mesh: h must be [N,D] or [1,N,D]")
    return h


class PairTerm(Protocol):
    """An extra additive logit term of one mesh's vertex pairs (the T-VAE's `SketchReadout`)."""

    def pairs(self, a: Tensor, b: Tensor) -> Tensor: ...  # [M] for vertex indices a, b

    def block(self, r0: int, r1: int, c0: int, c1: int) -> Tensor: ...  # [R,C]


def _check(threshold: float, chunk_size: int) -> None:
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"threshold must be in (0, 1), got {threshold}")
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")


@torch.no_grad()
def decode_all_pairs(
    head: EdgeHead,
    h: Tensor,
    threshold: float = 0.5,
    chunk_size: int = 65536,
    extra: PairTerm | None = None,
) -> PairScores:
    """Every pair i<j of one mesh, row block by row block (each block <= chunk_size pairs).

    ``extra``: a term added to every logit (`PairTerm`)."""
    _check(threshold, chunk_size)
    h = _single(h)
    n = h.shape[0]
    p, q = head.project(h)
    found_e, found_p = [], []
    r0 = 0
    while r0 < n - 1:
        cols = n - r0 - 1  # columns r0+1 .. n-1
        r1 = min(n - 1, r0 + max(1, chunk_size // cols))
        logit = head.grid_logits(p[r0:r1], q[r0:r1], p[r0 + 1 :], q[r0 + 1 :])  # [R, cols]
        if extra is not None:
            logit += extra.block(r0, r1, r0 + 1, n)
        i = torch.arange(r0, r1, device=h.device)[:, None]
        j = torch.arange(r0 + 1, n, device=h.device)[None]
        prob = torch.sigmoid(logit)
        keep = (j > i) & (prob >= threshold)
        ii, jj = keep.nonzero(as_tuple=True)
        found_e.append(torch.stack([ii + r0, jj + r0 + 1], 1))
        found_p.append(prob[ii, jj])
        r0 = r1
    return _scores(found_e, found_p, n, n * (n - 1) // 2, h.device)


@torch.no_grad()
def decode_pairs(
    head: EdgeHead,
    h: Tensor,
    pairs: Tensor,
    threshold: float = 0.5,
    chunk_size: int = 65536,
    extra: PairTerm | None = None,
) -> PairScores:
    """Score an explicit candidate list ``pairs [M,2]`` (i<j) of one mesh, in chunks."""
    _check(threshold, chunk_size)
    h = _single(h)
    n = h.shape[0]
    if pairs.dim() != 2 or pairs.shape[1] != 2:
        raise ValueError("pairs must be [M,2]")
    if pairs.numel() and (
        pairs.min() < 0 or pairs.max() >= n or (pairs[:, 0] >= pairs[:, 1]).any()
    ):
        raise ValueError(f"pairs must satisfy 0 <= i < j < {n}")
    p, q = head.project(h)
    found_e, found_p = [], []
    for s in range(0, len(pairs), chunk_size):
        c = pairs[s : s + chunk_size].to(h.device)
        logit = head.pair_logits(p, q, c[:, 0], c[:, 1])
        if extra is not None:
            logit = logit + extra.pairs(c[:, 0], c[:, 1])
        prob = torch.sigmoid(logit)
        keep = prob >= threshold
        found_e.append(c[keep])
        found_p.append(prob[keep])
    return _scores(found_e, found_p, n, len(pairs), h.device)


def _numpy(x: np.ndarray | Tensor) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, Tensor) else np.asarray(x)


def edge_recall(candidates: np.ndarray, edges: np.ndarray | Tensor, n: int) -> float:
    """Fraction of the true ``edges`` that appear among candidate pairs ``[M,2]`` (i<j)."""
    e = canonical_edges(_numpy(edges), n)
    if not len(e):
        return 1.0
    cand = np.asarray(candidates, np.int64).reshape(-1, 2)
    hit = np.isin(pair_keys(e[:, 0], e[:, 1], n), pair_keys(cand[:, 0], cand[:, 1], n))
    return float(hit.mean())


def knn_recall(coords: np.ndarray | Tensor, edges: np.ndarray | Tensor, k: int) -> float:
    """Fraction of the true edges that are kNN candidate pairs (the kNN mode's ceiling)."""
    pts = _numpy(coords)
    return edge_recall(knn_pairs(pts, k), edges, len(pts))


def decode_knn(
    head: EdgeHead,
    h: Tensor,
    coords: np.ndarray | Tensor,
    k: int,
    threshold: float = 0.5,
    chunk_size: int = 65536,
    true_edges: np.ndarray | Tensor | None = None,
    extra: PairTerm | None = None,
) -> PairScores:
    """Score only kNN candidate pairs; with ``true_edges``, also report their recall."""
    pts = _numpy(coords)
    cand = knn_pairs(pts, k)
    out = decode_pairs(head, h, torch.from_numpy(cand), threshold, chunk_size, extra)
    if true_edges is None:
        return out
    return PairScores(out.edges, out.probs, out.num_scored, edge_recall(cand, true_edges, len(pts)))


def _scores(
    edges: list[Tensor], probs: list[Tensor], n: int, scored: int, device: torch.device
) -> PairScores:
    if not edges:
        empty = torch.zeros(0, 2, dtype=torch.long, device=device)
        return PairScores(empty, torch.zeros(0, device=device), scored)
    e, p = torch.cat(edges).long(), torch.cat(probs).float()
    order = torch.argsort(e[:, 0] * n + e[:, 1])
    return PairScores(e[order], p[order], scored)
