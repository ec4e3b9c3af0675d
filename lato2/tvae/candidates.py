"""Training candidate pairs for the T-VAE edge head (paper §3.1).

Scoring all N^2 pairs per step is too costly, so each step scores: every true edge (the
positives), each vertex's K nearest *non-adjacent* vertices (hard negatives: geometry alone
would call them edges) and uniformly random pairs (easy negatives, which keep far pairs
from being predicted as edges at all-pairs inference).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from lato2.topology.edges import canonical_edges
from lato2.tvae.knn import keys_to_pairs, knn_indices, pair_keys


@dataclass(frozen=True)
class Candidates:
    pairs: Tensor  # [M,2] int64, i<j, unique, sorted
    labels: Tensor  # [M] float32, 1 for a true edge


def hard_negative_keys(points: np.ndarray, edges: np.ndarray, k: int) -> np.ndarray:
    """Pair keys of each vertex's ``k`` nearest non-adjacent vertices (fewer if N is small)."""
    n = len(points)
    if k <= 0 or n < 2:
        return np.zeros(0, np.int64)
    deg = np.bincount(edges.reshape(-1), minlength=n)
    nbr = knn_indices(points, k + int(deg.max(initial=0)))  # enough to skip every neighbour
    rows = np.broadcast_to(np.arange(n)[:, None], nbr.shape)
    keys = pair_keys(rows, nbr, n)
    non_edge = ~np.isin(keys, pair_keys(edges[:, 0], edges[:, 1], n))
    keep = non_edge & (np.cumsum(non_edge, axis=1) <= k)
    return keys[keep]


def random_pair_keys(n: int, count: int, generator: torch.Generator) -> np.ndarray:
    """``count`` pairs (i, j), i != j, uniform over ordered pairs, as unordered keys."""
    if n < 2 or count <= 0:
        return np.zeros(0, np.int64)
    i = torch.randint(n, (count,), generator=generator)
    j = torch.randint(n - 1, (count,), generator=generator)
    j = j + (j >= i).long()  # skip the diagonal without rejection
    return pair_keys(i.numpy(), j.numpy(), n)


def sample_candidates(
    vertices: np.ndarray | Tensor,
    edges: np.ndarray | Tensor,
    knn_k: int,
    num_random_per_vertex: int,
    generator: torch.Generator,
) -> Candidates:
    """Positives ∪ hard negatives ∪ ``num_random_per_vertex * N`` random pairs, deduplicated.

    Deterministic given the generator's state; labels come from the edge set, so a random
    pair that happens to be an edge is a positive, never a false negative.
    """
    pts = np.asarray(vertices.detach().cpu() if isinstance(vertices, Tensor) else vertices)
    pts = pts.astype(np.float64).reshape(-1, 3)
    n = len(pts)
    e = canonical_edges(edges.cpu().numpy() if isinstance(edges, Tensor) else edges, n)
    pos = pair_keys(e[:, 0], e[:, 1], n)
    keys = np.unique(
        np.concatenate(
            [
                pos,
                hard_negative_keys(pts, e, knn_k),
                random_pair_keys(n, num_random_per_vertex * n, generator),
            ]
        )
    )
    labels = np.isin(keys, pos).astype(np.float32)
    return Candidates(torch.from_numpy(keys_to_pairs(keys, n)), torch.from_numpy(labels))
