"""Classical connectivity for a bare vertex set: what a user would pick instead of the T-Flow.

- ``knn4``: the symmetric 4-nearest-neighbour graph (an edge when either end is among the
  other's 4 nearest), faces recovered from it like any predicted graph;
- ``bpa``: pymeshlab ball pivoting, with normals estimated from the vertices alone (10
  neighbours) and the ball radius left to pymeshlab's automatic guess; its own triangles are
  the faces and their sides the edges.

Both are scored with the T-VAE's scorer, so their rows sit beside the learned ones.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import torch

from lato2.config import Params
from lato2.data.store import SampleStore
from lato2.topology.edges import canonical_edges
from lato2.tvae.evaluate import EVAL_KEYS, MeshResult, score_edges
from lato2.tvae.knn import knn_indices
from lato2.tvae.pairs import PairScores

Anchor = Literal["knn4", "bpa"]
ANCHORS: tuple[str, ...] = ("knn4", "bpa")


def knn_graph(vertices: np.ndarray, k: int = 4) -> np.ndarray:
    """Edges ``[E,2]`` (i<j, sorted) of the symmetric k-nearest-neighbour graph."""
    v = np.asarray(vertices, np.float64)
    nn = knn_indices(v, min(k, len(v) - 1))
    rows = np.repeat(np.arange(len(v)), nn.shape[1])
    return canonical_edges(np.stack([rows, nn.reshape(-1)], 1), len(v))


def ball_pivoting(vertices: np.ndarray) -> tuple[np.ndarray, list[list[int]]]:
    """``(edges [E,2], triangles)`` of ball pivoting over the vertices (indices kept)."""
    import pymeshlab

    v = np.asarray(vertices, np.float64)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v))
    ms.compute_normal_for_point_clouds(k=10)
    ms.generate_surface_reconstruction_ball_pivoting()
    m = ms.current_mesh()
    if m.vertex_number() != len(v) or not np.allclose(m.vertex_matrix(), v):
        raise RuntimeError("ball pivoting changed the vertex set")
    tris = np.asarray(m.face_matrix(), np.int64).reshape(-1, 3)
    sides = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    return canonical_edges(sides, len(v)), tris.tolist()


@torch.no_grad()
def evaluate_anchor(
    anchor: Anchor, store: SampleStore, indices: Sequence[int], params: Params
) -> list[MeshResult]:
    """Scores of ``anchor`` on the meshes at store positions ``indices``."""
    if anchor not in ANCHORS:
        raise ValueError(f"unknown anchor {anchor!r}; expected one of {ANCHORS}")
    out = []
    for i in indices:
        item = store.get(int(i), keys=EVAL_KEYS)
        v = np.asarray(item["vertices"], np.float64)
        faces = None
        if anchor == "knn4":
            edges = knn_graph(v, 4)
        else:
            edges, faces = ball_pivoting(v)
        e = torch.as_tensor(edges, dtype=torch.long).reshape(-1, 2)
        pred = PairScores(e, torch.ones(len(e)), len(e))
        # the anchors are never too dense to try: their degree is bounded by construction
        out.append(score_edges(pred, item, params, float("inf"), faces))
    return out
