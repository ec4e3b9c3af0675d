"""Which fan triangles touch each polygon edge, for the edge sampling modes.

Edge points are sampled on the artist's polygon edges (``PolyMesh.edges()``), never on the
fan diagonals: those edges are what the T-VAE learns. Every polygon boundary edge lies in
exactly one fan triangle of its polygon, found here without any search.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lato2.mesh.polymesh import PolyMesh


@dataclass(frozen=True)
class EdgeAdjacency:
    edges: np.ndarray  # [E,2] int64 polygon edges, i<j, sorted (PolyMesh.edges())
    tri: np.ndarray  # [E,2] int64 adjacent fan triangles; -1 where absent
    opposite: np.ndarray  # [E,2] int64 vertex of that triangle opposite the edge; -1 if absent


def half_edge_triangles(mesh: PolyMesh) -> tuple[np.ndarray, np.ndarray]:
    """For each half-edge of ``mesh.half_edges()``: (its fan triangle, the opposite vertex).

    Polygon corners c0..c(n-1), fan triangle k = (c0, c(k+1), c(k+2)). Half-edge l = (cl, cl+1):
    l = 0 lies in triangle 0 (opposite c2); 1 <= l <= n-2 in triangle l-1 (opposite c0);
    l = n-1 in triangle n-3 (opposite c(n-2)).
    """
    fs = mesh.face_size
    starts = mesh.face_offsets[:-1]
    tri_start = np.cumsum(fs - 2) - (fs - 2)
    poly = np.repeat(np.arange(len(fs)), fs)
    local = np.arange(mesh.face_index.size) - starts[poly]
    n = fs[poly]
    tri_local = np.clip(local - 1, 0, n - 3)
    opp_local = np.where(local == 0, 2, np.where(local == n - 1, n - 2, 0))
    return tri_start[poly] + tri_local, mesh.face_index[starts[poly] + opp_local]


def edge_adjacency(mesh: PolyMesh, usable_tri: np.ndarray) -> EdgeAdjacency:
    """Up to two usable adjacent triangles per polygon edge, in polygon order.

    ``usable_tri`` [T] bool marks the triangles that may be used (non-degenerate). A
    non-manifold edge (3+ faces) keeps its first two, so the result depends on the input face
    order only; an edge with no usable triangle gets -1 twice. ``edges`` equals
    ``mesh.edges()``, computed on int64 keys (faster than a row-wise unique).
    """
    nv = max(mesh.num_vertices, 1)
    he = np.sort(mesh.half_edges(), axis=1)
    tri, opp = half_edge_triangles(mesh)
    proper = he[:, 0] != he[:, 1]
    he, tri, opp = he[proper], tri[proper], opp[proper]
    keys, eid = np.unique(he[:, 0] * nv + he[:, 1], return_inverse=True)
    edges = np.stack([keys // nv, keys % nv], axis=1)
    ok = usable_tri[tri]
    eid, tri, opp = eid.reshape(-1)[ok], tri[ok], opp[ok]
    order = np.argsort(eid, kind="stable")
    eid, tri, opp = eid[order], tri[order], opp[order]
    first = np.searchsorted(eid, np.arange(len(edges)), side="left")
    count = np.bincount(eid, minlength=len(edges))
    out_tri = np.full((len(edges), 2), -1, np.int64)
    out_opp = np.full((len(edges), 2), -1, np.int64)
    for slot in range(2):
        has = count > slot
        out_tri[has, slot] = tri[first[has] + slot]
        out_opp[has, slot] = opp[first[has] + slot]
    return EdgeAdjacency(edges=edges, tri=out_tri, opposite=out_opp)
