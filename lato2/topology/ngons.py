"""Faces in the gaps the triangles and quads left: orbits of free half-edges.

Once the small faces are chosen and consistently wound, each vertex's faces form *fans*:
chains of consecutive wedges, counter-clockwise around the wound normal. A missing face at a
vertex fills the gap between the end of one fan and the start of the next. Where a vertex has
one gap (the common case: a boundary vertex of the chosen surface) the gap is known from the
faces alone, with no projection; only where a vertex has several gaps are the fans put in
angular order around the wound normal (taken from the faces at the vertex, else spread from
its neighbours). Following gap after gap is a permutation of the free half-edges; its short,
simple, near-planar orbits are the missing faces (and holes; see ``holes``). Vectorised: every
orbit is followed for at most ``max_sides`` steps at once.
"""

from __future__ import annotations

import numpy as np

from lato2.topology.graph import Graph
from lato2.topology.orient import corner_normals
from lato2.topology.rotation import tangent_angles, unit
from lato2.topology.select import Candidates, nonplanarity

SPREAD_STEPS = 4  # rings over which a wound normal spreads to vertices without faces


def wound_normals(x: np.ndarray, g: Graph, faces: Candidates) -> np.ndarray:
    """[V,3] unit normal of the wound faces at each vertex; at a vertex without faces the sum
    over its neighbours (up to ``SPREAD_STEPS`` rings away), else zero."""
    n = unit(corner_normals(faces, x))
    for _ in range(SPREAD_STEPS):
        empty = ~n.any(1)
        if not empty.any():
            break
        near = np.stack([np.bincount(g.src, n[g.nbr, k], g.num_vertices) for k in range(3)], 1)
        n[empty] = unit(near[empty])
    return n


def _chain_tails(link: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Last slot reached from each slot along ``link`` (-1 = none), by pointer doubling; and
    whether it was reached (False inside a closed fan)."""
    idx = np.arange(len(link))
    ptr = np.where(link >= 0, link, idx)
    for _ in range(64):
        nxt = ptr[ptr]
        if (nxt == ptr).all():
            break
        ptr = nxt
    return ptr, link[ptr] < 0


def gap_successor(x: np.ndarray, g: Graph, faces: Candidates) -> tuple[np.ndarray, np.ndarray]:
    """[2E] for each slot ``v -> u`` whose half-edge ``u -> v`` is free: the slot ``w -> v``
    of the next free half-edge ``v -> w`` of the same missing face; -1 elsewhere or where the
    faces at ``v`` are not an edge-manifold, consistently wound fan set. And [2E] bool: that
    step is sure (``v`` has a single gap, so no angular order was needed)."""
    ns = len(g.src)
    out = np.full(ns, -1, np.int64)
    sure = np.zeros(ns, bool)
    if ns == 0:
        return out, sure
    prv, nxt = faces.neighbours()
    sp, sq = g.slot(faces.verts, prv), g.slot(faces.verts, nxt)
    ok = (sp >= 0) & (sq >= 0)
    sp, sq = sp[ok], sq[ok]
    # a face with corner (p, v, q) fills the wedge from q counter-clockwise to p
    link = np.full(ns, -1, np.int64)
    link[sq] = sp
    bad_slot = (np.bincount(sq, minlength=ns) > 1) | (np.bincount(sp, minlength=ns) > 1)
    bad = np.bincount(g.src, bad_slot, g.num_vertices) > 0
    has_in = np.zeros(ns, bool)
    has_in[sp] = True
    tail, reached = _chain_tails(link)
    normal = wound_normals(x, g, faces)
    head = np.flatnonzero(~has_in & reached & ~bad[g.src] & normal[g.src].any(1))
    v = g.src[head]
    u = unit(x[g.nbr[head]] - x[v])
    ang = tangent_angles(u, v, normal)
    if not len(head):
        return out, sure
    order = np.lexsort((ang, v))
    head, v = head[order], v[order]
    start = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])
    count = np.diff(np.r_[start, len(v)])
    pos = np.arange(len(v))
    first, last = np.repeat(start, count), np.repeat(start + count - 1, count)
    before = np.where(pos > first, pos - 1, last)  # the fan clockwise before, cyclically
    w_slot = tail[head[before]]
    out[head] = g.slot(g.nbr[w_slot], g.src[w_slot])
    sure[head] = np.repeat(count == 1, count)
    return out, sure


def free_orbits(
    x: np.ndarray,
    g: Graph,
    faces: Candidates,
    max_sides: int,
    max_nonplanarity: float,
    min_sides: int = 3,
) -> tuple[Candidates, np.ndarray]:
    """Orbits of ``min_sides``..``max_sides`` free half-edges of ``g`` that are simple cycles
    with non-planarity at most ``max_nonplanarity``, wound like the faces around them; and
    whether each was traced through single-gap vertices only (sure)."""
    step, sure = gap_successor(x, g, faces)
    start = np.flatnonzero(step >= 0)
    if max_sides < min_sides or not len(start):
        return Candidates.from_blocks([]), np.zeros(0, bool)
    walk = [start]
    for _ in range(max_sides - 1):
        walk.append(np.where(walk[-1] >= 0, step[np.maximum(walk[-1], 0)], -1))
    w = np.stack(walk, 1)  # [H, max_sides] head slots along each orbit
    nxt = np.where(w >= 0, step[np.maximum(w, 0)], -1)
    back = nxt == start[:, None]  # closes after j+1 steps
    length = np.where(back.any(1), back.argmax(1) + 1, 0)
    col = np.arange(max_sides)[None, :]
    inside = col < length[:, None]
    ok = (length >= min_sides) & (np.where(inside, w, len(step)) >= start[:, None]).all(1)
    all_sure = np.where(inside, sure[np.maximum(w, 0)], True).all(1)
    blocks, sure_blocks = [], []
    for k in np.unique(length[ok]):
        pick = ok & (length == k)
        rows = g.src[w[pick, :k]]
        srt = np.sort(rows, 1)
        simple = (srt[:, 1:] != srt[:, :-1]).all(1)
        blocks.append(rows[simple])
        sure_blocks.append(all_sure[pick][simple])
    c = Candidates.from_blocks(blocks)
    flat = nonplanarity(x, c) <= max_nonplanarity
    sure_c = np.concatenate(sure_blocks) if sure_blocks else np.zeros(0, bool)
    return c.subset(np.flatnonzero(flat)), sure_c[flat]
