"""Edge-list validation shared by the candidate sampler, pair decoding and the T-VAE batch."""

from __future__ import annotations

import numpy as np


def canonical_edges(edges: np.ndarray, n: int) -> np.ndarray:
    """Unique undirected edges ``[E,2]`` int64 with i<j, sorted; bad input raises.

    Either orientation and duplicates are accepted (they describe the same graph); self
    loops and out-of-range indices are errors, since they would silently corrupt the labels.
    """
    e = np.asarray(edges)
    if e.size == 0:
        return np.zeros((0, 2), np.int64)
    if e.ndim != 2 or e.shape[1] != 2:
        raise ValueError(f"edges must be [E,2], got shape {e.shape}")
    if not np.issubdtype(e.dtype, np.integer):
        raise ValueError(f"edges must be integers, got {e.dtype}")
    e = e.astype(np.int64)
    if e.min() < 0 or e.max() >= n:
        raise ValueError(f"edge index out of range for {n} vertices")
    if (e[:, 0] == e[:, 1]).any():
        raise ValueError("edges contain a self loop (i, i)")
    return np.unique(np.sort(e, axis=1), axis=0)
