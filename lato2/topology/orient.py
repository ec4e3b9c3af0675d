"""Consistent orientation: flip faces so that every edge shared by two faces is walked in
opposite directions by them, then turn each closed component outward.

The face-adjacency graph is searched once from a virtual root joined to every component, and
the flip parity is pushed down the BFS tree by pointer doubling (no Python loop over faces).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from lato2.topology.select import Candidates


def _flip_parity(c: Candidates, num_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Faces to reverse so that shared edges disagree in direction ([N] bool), and the id of
    the top face of each face's component ([N] int)."""
    n = len(c)
    _, nxt = c.neighbours()
    a, b = c.verts, nxt
    fid = np.repeat(np.arange(n), c.size)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * num_vertices + hi
    order = np.argsort(key, kind="stable")
    key_s = key[order]
    first = np.r_[True, key_s[1:] != key_s[:-1]]
    run = np.cumsum(first) - 1
    run_len = np.bincount(run)
    pair = run_len[run] == 2  # manifold edges only
    idx = order[pair].reshape(-1, 2)  # the two half-edges of each shared edge
    f1, f2 = fid[idx[:, 0]], fid[idx[:, 1]]
    same_dir = a[idx[:, 0]] == a[idx[:, 1]]  # walked the same way: one must flip
    keep = f1 != f2
    f1, f2, same_dir = f1[keep], f2[keep], same_dir[keep]
    root = n
    faces = coo_matrix((np.ones(len(f1)), (f1, f2)), shape=(n, n)).tocsr()
    ncomp, comp = connected_components(faces, directed=False)
    tops = np.full(ncomp, n)
    np.minimum.at(tops, comp, np.arange(n))
    rows = np.concatenate([f1, f2, np.full(ncomp, root)])
    cols = np.concatenate([f2, f1, tops])
    adj = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n + 1, n + 1)).tocsr()
    _, pred = breadth_first_order(adj, root, directed=False, return_predecessors=True)
    nodes = np.arange(n)
    p = np.where(pred[:n] < 0, root, pred[:n])
    # relation of each tree edge (parent -> node): true if the two walk their edge the same way
    pk = np.minimum(f1, f2) * (n + 1) + np.maximum(f1, f2)
    o = np.argsort(pk, kind="stable")
    pk_s, sd_s = pk[o], same_dir[o]
    linked = p != root
    q = np.minimum(nodes, p) * (n + 1) + np.maximum(nodes, p)
    rel = np.zeros(n, bool)
    if len(pk_s):
        pos = np.minimum(np.searchsorted(pk_s, q), len(pk_s) - 1)
        rel = linked & sd_s[pos]
    # pointer doubling up the tree: parity to the component's top face, and that face's id
    anc = np.where(linked, p, nodes)
    acc = rel.copy()
    while (anc != anc[anc]).any():
        acc = acc ^ np.where(anc != nodes, acc[anc], False)
        anc = anc[anc]
    return acc, anc


def reverse(c: Candidates, flip: np.ndarray) -> Candidates:
    """Reverse the winding of the cycles where ``flip`` is true (first corner kept)."""
    size = c.size
    start = np.repeat(c.offsets[:-1], size)
    local = np.arange(len(c.verts)) - start
    k = np.repeat(size, size)
    rev = np.where(local == 0, 0, k - local)
    f = np.repeat(flip, size)
    idx = np.where(f, start + rev, start + local)
    return Candidates(c.verts[idx], c.offsets)


def orient(c: Candidates, vertices: np.ndarray) -> Candidates:
    """Consistently wind the faces; each component then gets a non-negative signed volume."""
    if not len(c):
        return c
    x = np.asarray(vertices, dtype=np.float64)
    flip, lab = _flip_parity(c, len(x))
    c = reverse(c, flip)
    # signed volume per component from the fan triangulation of each face
    n = len(c)
    size = c.size
    ntri = size - 2
    fid = np.repeat(np.arange(n), ntri)
    s = np.repeat(c.offsets[:-1], ntri)
    j = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    p0, p1, p2 = x[c.verts[s]], x[c.verts[s + j + 1]], x[c.verts[s + j + 2]]
    vol = np.einsum("ij,ij->i", p0, np.cross(p1, p2))
    comp_vol = np.bincount(lab[fid], vol, n)
    return reverse(c, comp_vol[lab] < 0)


def corner_normals(c: Candidates, vertices: np.ndarray) -> np.ndarray:
    """[V,3] sum of the unit corner normals of the (oriented) faces at each vertex; zero at a
    vertex without faces. On a sharp corner this is the direction the faces open towards,
    which a normal fitted to the neighbour positions alone often misses."""
    x = np.asarray(vertices, dtype=np.float64)
    out = np.zeros_like(x)
    if not len(c):
        return out
    prv, nxt = c.neighbours()
    p = x[c.verts]
    n = np.cross(p - x[prv], x[nxt] - p)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    for k in range(3):
        out[:, k] = np.bincount(c.verts, n[:, k], len(x))
    return out
