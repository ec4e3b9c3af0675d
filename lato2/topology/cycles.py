"""Candidate faces: every 3-cycle and every chordless 4-cycle of a graph, vectorised.

Triangles come from pairs of "forward" neighbours (lower to higher degree rank) closed by an
edge; quads from pairs of length-2 paths sharing both end points. No Python loop runs over
vertices or edges, so a 100K-edge graph costs a few sorts and binary searches.
"""

from __future__ import annotations

import numpy as np

from lato2.topology.graph import Graph


def block_pairs(indptr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All index pairs (i, j), i < j, inside each CSR block ``indptr[v]:indptr[v+1]``."""
    n = int(indptr[-1])
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    block = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
    cnt = indptr[1:][block] - np.arange(n) - 1  # partners after each position
    first = np.repeat(np.arange(n), cnt)
    off = np.arange(len(first)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    return first, first + 1 + off


def triangles(g: Graph) -> np.ndarray:
    """Every 3-clique once, as ``[T,3]`` rows sorted ascending."""
    rank = np.lexsort((np.arange(g.num_vertices), g.degree))
    r = np.empty(g.num_vertices, np.int64)
    r[rank] = np.arange(g.num_vertices)
    fwd = r[g.nbr] > r[g.src]
    src, nbr = g.src[fwd], g.nbr[fwd]  # still grouped by src
    indptr = np.zeros(g.num_vertices + 1, np.int64)
    np.cumsum(np.bincount(src, minlength=g.num_vertices), out=indptr[1:])
    i, j = block_pairs(indptr)
    a, b, c = src[i], nbr[i], nbr[j]
    keep = g.has_edge(b, c)
    tri = np.sort(np.stack([a[keep], b[keep], c[keep]], 1), axis=1)
    return tri[np.lexsort(tri.T[::-1])] if len(tri) else np.zeros((0, 3), np.int64)


def chordless_quads(g: Graph, chords: Graph | None = None) -> np.ndarray:
    """Every chordless 4-cycle once, as ``[Q,4]`` rows in cyclic order ``x, m1, y, m2``.

    A cycle is listed from the diagonal that holds its smallest vertex x. ``chords`` is the
    graph whose edges count as chords (default ``g``): a weak, improbable diagonal may be left
    out of it so that the quad it cuts stays a candidate.
    """
    chords = g if chords is None else chords
    i, j = block_pairs(g.indptr)
    m, x, y = g.src[i], g.nbr[i], g.nbr[j]  # x < y (sorted neighbour lists)
    keep = (x < m) & ~chords.has_edge(x, y)
    m, x, y = m[keep], x[keep], y[keep]
    key = x * g.num_vertices + y
    order = np.lexsort((m, key))
    key, m, x, y = key[order], m[order], x[order], y[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    indptr = np.r_[starts, len(key)]
    p, q = block_pairs(indptr)
    keep = ~chords.has_edge(m[p], m[q])
    p, q = p[keep], q[keep]
    quads = np.stack([x[p], m[p], y[p], m[q]], 1)
    return quads if len(quads) else np.zeros((0, 4), np.int64)


def covered_triangles(x: np.ndarray, g: Graph, tri: np.ndarray, flat: float = 0.25) -> np.ndarray:
    """[T] bool: a common neighbour of all three corners lies inside the triangle, near its
    plane. Such a 3-cycle is the outline of a fan (a flattened tetrahedron), not a face; at
    degree-3 corners the rotation system alone cannot tell."""
    if not len(tri):
        return np.zeros(0, bool)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    deg = g.degree[a]
    rows = np.repeat(np.arange(len(tri)), deg)
    d = g.nbr[
        np.repeat(g.indptr[a], deg)
        + np.arange(int(deg.sum()))
        - np.repeat(np.cumsum(deg) - deg, deg)
    ]
    ok = (d != b[rows]) & (d != c[rows]) & g.has_edge(b[rows], d) & g.has_edge(c[rows], d)
    rows, d = rows[ok], d[ok]
    pa, pb, pc, pd = x[a[rows]], x[b[rows]], x[c[rows]], x[d]
    n = np.cross(pb - pa, pc - pa)
    area2 = np.linalg.norm(n, axis=1)
    nn = n / np.maximum(area2, 1e-300)[:, None]
    height = np.abs(((pd - pa) * nn).sum(1))
    inside = np.ones(len(rows), bool)
    for p, q in ((pa, pb), (pb, pc), (pc, pa)):
        inside &= (np.cross(q - p, pd - p) * nn).sum(1) > 0
    hit = inside & (height < flat * np.sqrt(area2))
    return np.bincount(rows[hit], minlength=len(tri)) > 0
