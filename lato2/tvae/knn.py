"""k-nearest-neighbour pairs: hard negatives in training and the kNN decoding mode."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def knn_indices(points: np.ndarray, k: int) -> np.ndarray:
    """``[N, min(k, N-1)]`` nearest other vertices of each vertex, nearest first.

    Self is removed by index, not by position 0, so duplicate positions cannot drop a real
    neighbour or keep self. Deterministic for a fixed input.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(pts)
    k = min(int(k), n - 1)
    if k <= 0:
        return np.zeros((n, 0), np.int64)
    _, idx = cKDTree(pts).query(pts, k=k + 1)
    idx = np.asarray(idx, np.int64).reshape(n, k + 1)
    not_self = idx != np.arange(n)[:, None]
    order = np.argsort(~not_self, axis=1, kind="stable")[:, :k]  # first k non-self entries
    return np.take_along_axis(idx, order, axis=1)


def pair_keys(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """One int64 key per unordered pair: ``min * n + max``."""
    return np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b)


def keys_to_pairs(keys: np.ndarray, n: int) -> np.ndarray:
    return np.stack([keys // n, keys % n], axis=1).astype(np.int64).reshape(-1, 2)


def knn_pairs(points: np.ndarray, k: int) -> np.ndarray:
    """Unique unordered kNN pairs ``[M,2]`` (i<j, sorted): a pair is kept if either end has
    the other among its k nearest."""
    nbr = knn_indices(points, k)
    n = len(nbr)
    rows = np.repeat(np.arange(n), nbr.shape[1])
    return keys_to_pairs(np.unique(pair_keys(rows, nbr.reshape(-1), n)), n)
