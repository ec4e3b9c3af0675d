"""Edge-list validation shared by face recovery, the candidate sampler, pair decoding and the
T-VAE batch: one place decides what a well-formed undirected edge list is."""

from __future__ import annotations

import numpy as np


def check_edges(edges: np.ndarray, n: int) -> np.ndarray:
    """``edges`` as int64 ``[E,2]`` in the given order and orientation; bad input raises.

    Self loops and out-of-range indices are errors, since they would silently corrupt the
    faces and labels built from the list.
    """
    e = np.asarray(edges)
    if e.size == 0:
        return np.zeros((0, 2), np.int64)
    if e.ndim != 2 or e.shape[1] != 2:
        raise ValueError(f"edges must have shape [E,2], got {e.shape}")
    if not np.issubdtype(e.dtype, np.integer):
        raise ValueError(f"edges must hold integers, got dtype {e.dtype}")
    e = e.astype(np.int64)
    if e.min() < 0 or e.max() >= n:
        raise ValueError(f"edge index out of range for {n} vertices")
    loops = np.flatnonzero(e[:, 0] == e[:, 1])
    if loops.size:
        i = int(e[loops[0], 0])
        raise ValueError(f"edges contain a self loop ({i}, {i}); a self-loop is no edge")
    return e


def canonical_edges(edges: np.ndarray, n: int) -> np.ndarray:
    """Unique undirected edges ``[E,2]`` int64 with i<j, sorted; bad input raises.

    Either orientation and duplicates are accepted (they describe the same graph).
    """
    return np.unique(np.sort(check_edges(edges, n), axis=1), axis=0)
