"""N-gons (5+ sides) by face tracing in the gaps the triangles and quads left.

Once the small faces are found and consistently wound, each of them tells the rotation at its
corners which way round is "counter-clockwise". With that sign per vertex the rotation system
defines a permutation of directed edges (next edge of the same face); the orbits made only of
directed edges no face uses yet are the remaining faces, and holes. Short, simple, near-planar
orbits become n-gons. Vectorised: every orbit is followed for at most ``max_sides`` steps at
once.
"""

from __future__ import annotations

import numpy as np

from lato2.topology.graph import Graph
from lato2.topology.rotation import Rotation
from lato2.topology.select import Candidates, nonplanarity


def rotation_sign(g: Graph, rot: Rotation, faces: Candidates) -> np.ndarray:
    """[V] +1 where the wound faces turn with ``rot.succ``, -1 against it, 0 unknown."""
    prv, nxt = faces.neighbours()
    v = faces.verts
    sa, sb = g.slot(v, prv), g.slot(v, nxt)
    ok = (sa >= 0) & (sb >= 0)
    sa, sb, v = sa[ok], sb[ok], v[ok]
    vote = (rot.succ[sb] == sa).astype(np.int64) - (rot.succ[sa] == sb)
    return np.sign(np.bincount(v, vote, g.num_vertices)).astype(np.int64)


def trace_ngons(
    x: np.ndarray,
    g: Graph,
    rot: Rotation,
    faces: Candidates,
    max_sides: int,
    max_nonplanarity: float,
) -> Candidates:
    """Orbits of 5..``max_sides`` free directed edges of ``g`` that are simple, near-planar
    cycles through vertices of known rotation sign."""
    ns = len(g.src)
    if max_sides < 5 or ns == 0:
        return Candidates.from_blocks([])
    sign = rotation_sign(g, rot, faces)
    _, nxt = faces.neighbours()
    used = np.zeros(ns, bool)
    s = g.slot(faces.verts, nxt)
    used[s[s >= 0]] = True
    twin = g.slot(g.nbr, g.src)
    step = np.where(sign[g.nbr] > 0, rot.pred[twin], rot.succ[twin])
    start = np.flatnonzero(~used & (sign[g.src] != 0))
    walk = [start]
    for _ in range(max_sides - 1):
        walk.append(step[walk[-1]])
    w = np.stack(walk, 1)  # [H, max_sides] directed edges
    back = step[w] == start[:, None]  # closes after j+1 edges
    length = np.where(back.any(1), back.argmax(1) + 1, 0)
    keep = length >= 5
    w, length, start = w[keep], length[keep], start[keep]
    col = np.arange(max_sides)[None, :]
    inside = col < length[:, None]
    ok = ~(used[w] & inside).any(1) & (sign[g.src[w]] != 0).all(1, where=inside)
    ok &= (np.where(inside, w, ns) >= start[:, None]).all(1)  # list each orbit once
    blocks = []
    for k in np.unique(length[ok]):
        rows = g.src[w[ok & (length == k), :k]]
        srt = np.sort(rows, 1)
        rows = rows[(srt[:, 1:] != srt[:, :-1]).all(1)]
        if len(rows):
            blocks.append(rows)
    c = Candidates.from_blocks(blocks)
    return c.subset(np.flatnonzero(nonplanarity(x, c) <= max_nonplanarity))
