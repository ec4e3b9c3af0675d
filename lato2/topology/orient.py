"""Consistent orientation: flip faces so that every edge shared by two faces is walked in
opposite directions by them, then turn each part outward.

Edge-connected components are wound exactly. Components that meet only at vertices (the
faces between them are still missing, e.g. n-gons not traced yet) are wound so that their
normals agree there: otherwise each would get an arbitrary sign and the gaps between them
could not be traced. A relation graph is searched once from a virtual root joined to every
component, and the flip parity is pushed down the BFS tree by pointer doubling (no Python
loop over faces).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from lato2.topology.cycles import block_pairs
from lato2.topology.rotation import unit
from lato2.topology.select import Candidates


def tree_parity(
    n: int, a: np.ndarray, b: np.ndarray, rel: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Parity of each of ``n`` nodes relative to the top (smallest) node of its component in
    the graph of relations ``(a[k], b[k])``, taken along a BFS tree (``rel[k]`` true: the two
    differ); and that top node's id. Pointer doubling, no Python loop over nodes."""
    root = n
    if len(a):
        ncomp, comp = connected_components(
            coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)), directed=False
        )
    else:
        ncomp, comp = n, np.arange(n)
    tops = np.full(ncomp, n)
    np.minimum.at(tops, comp, np.arange(n))
    rows = np.concatenate([a, b, np.full(ncomp, root)])
    cols = np.concatenate([b, a, tops])
    adj = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n + 1, n + 1)).tocsr()
    _, pred = breadth_first_order(adj, root, directed=False, return_predecessors=True)
    nodes = np.arange(n)
    p = np.where(pred[:n] < 0, root, pred[:n])
    pk = np.minimum(a, b) * (n + 1) + np.maximum(a, b)
    o = np.argsort(pk, kind="stable")
    pk_s, rel_s = pk[o], rel[o]
    linked = p != root
    q = np.minimum(nodes, p) * (n + 1) + np.maximum(nodes, p)
    acc = np.zeros(n, bool)
    if len(pk_s):
        pos = np.minimum(np.searchsorted(pk_s, q), len(pk_s) - 1)
        acc = linked & rel_s[pos]
    anc = np.where(linked, p, nodes)
    while (anc != anc[anc]).any():
        acc = acc ^ np.where(anc != nodes, acc[anc], False)
        anc = anc[anc]
    return acc, anc


def _edge_relations(c: Candidates, num_vertices: int) -> tuple[np.ndarray, ...]:
    """Pairs of faces sharing a manifold edge, and whether they walk it the same way."""
    n = len(c)
    _, nxt = c.neighbours()
    a, b = c.verts, nxt
    fid = np.repeat(np.arange(n), c.size)
    key = np.minimum(a, b) * num_vertices + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    key_s = key[order]
    first = np.r_[True, key_s[1:] != key_s[:-1]]
    run = np.cumsum(first) - 1
    pair = np.bincount(run)[run] == 2  # manifold edges only
    idx = order[pair].reshape(-1, 2)  # the two half-edges of each shared edge
    f1, f2 = fid[idx[:, 0]], fid[idx[:, 1]]
    same_dir = a[idx[:, 0]] == a[idx[:, 1]]  # walked the same way: one must flip
    keep = f1 != f2
    return f1[keep], f2[keep], same_dir[keep]


def _vertex_relations(c: Candidates, x: np.ndarray, comp: np.ndarray) -> tuple[np.ndarray, ...]:
    """Pairs of (edge-connected, wound) components meeting at vertices, and whether their
    corner normals there point apart (summed over the shared vertices). Components that
    share no edge are linked only through the faces still missing between them."""
    n = int(comp.max()) + 1 if len(comp) else 0
    fid = np.repeat(np.arange(len(c)), c.size)
    cid = comp[fid]
    lo = np.full(int(c.verts.max()) + 1 if len(c.verts) else 0, n)
    hi = np.full_like(lo, -1)
    np.minimum.at(lo, c.verts, cid)
    np.maximum.at(hi, c.verts, cid)
    mixed = np.flatnonzero(lo[c.verts] != hi[c.verts])  # corners where components meet
    if not len(mixed):
        return (np.zeros(0, np.int64),) * 2 + (np.zeros(0, bool),)
    key = c.verts[mixed] * n + cid[mixed]
    uk, inv = np.unique(key, return_inverse=True)
    cn = _corner_normal(c, x, mixed)
    nrm = unit(np.stack([np.bincount(inv, w, len(uk)) for w in cn.T], 1))
    v, cc = uk // n, uk % n
    start = np.flatnonzero(np.r_[True, v[1:] != v[:-1]]) if len(v) else np.zeros(0, np.int64)
    i, j = block_pairs(np.r_[start, len(v)])
    vote = np.einsum("ij,ij->i", nrm[i], nrm[j])
    pk = cc[i] * n + cc[j]
    upk, pinv = np.unique(pk, return_inverse=True)
    total = np.bincount(pinv, vote, len(upk))
    keep = np.abs(total) > 1e-9
    return upk[keep] // n, upk[keep] % n, total[keep] < 0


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
    """Consistently wind the faces: across shared edges exactly, across components that only
    share vertices by their normals there; each resulting part then gets a non-negative
    signed volume."""
    if not len(c):
        return c
    x = np.asarray(vertices, dtype=np.float64)
    f1, f2, same_dir = _edge_relations(c, len(x))
    flip, top = tree_parity(len(c), f1, f2, same_dir)
    _, comp = np.unique(top, return_inverse=True)
    lab = comp
    if comp.max() > 0:
        c1, c2, apart = _vertex_relations(reverse(c, flip), x, comp)
        cflip, ctop = tree_parity(int(comp.max()) + 1, c1, c2, apart)
        flip, lab = flip ^ cflip[comp], ctop[comp]
    # signed volume per part from the fan triangulation of each face, as it will be wound
    n = len(c)
    ntri = c.size - 2
    fid = np.repeat(np.arange(n), ntri)
    s = np.repeat(c.offsets[:-1], ntri)
    j = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    p0, p1, p2 = x[c.verts[s]], x[c.verts[s + j + 1]], x[c.verts[s + j + 2]]
    vol = np.einsum("ij,ij->i", p0, np.cross(p1, p2)) * np.where(flip, -1.0, 1.0)[fid]
    part_vol = np.bincount(lab[fid], vol, n)
    return reverse(c, flip ^ (part_vol[lab] < 0))


def _corner_normal(c: Candidates, x: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
    """[sum k, 3] unit normal of every corner (or of corners ``idx``), by the winding (zero
    where degenerate)."""
    prv, nxt = c.neighbours()
    v = c.verts
    if idx is not None:
        v, prv, nxt = v[idx], prv[idx], nxt[idx]
    p = x[v]
    return unit(np.cross(p - x[prv], x[nxt] - p))


def corner_normals(c: Candidates, vertices: np.ndarray, at: np.ndarray | None = None) -> np.ndarray:
    """[V,3] sum of the unit corner normals of the (oriented) faces at each vertex (only at
    the vertices where the [V] mask ``at`` holds, if given); zero at a vertex without faces.
    On a sharp corner this is the direction the faces open towards, which a normal fitted to
    the neighbour positions alone often misses."""
    x = np.asarray(vertices, dtype=np.float64)
    out = np.zeros_like(x)
    if not len(c):
        return out
    idx = None if at is None else np.flatnonzero(at[c.verts])
    n = _corner_normal(c, x, idx)
    v = c.verts if idx is None else c.verts[idx]
    for k in range(3):
        out[:, k] = np.bincount(v, n[:, k], len(x))
    return out
