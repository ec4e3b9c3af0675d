"""Faces in the gaps the triangles and quads left: orbits of free half-edges.

Once the small faces are chosen and consistently wound, each vertex's faces form *fans*:
chains of consecutive wedges, counter-clockwise around the wound normal. A missing face at a
vertex fills the gap between the end of one fan and the start of the next. Where a vertex has
one gap (the common case: a boundary vertex of the chosen surface) the gap is known from the
faces alone, with no projection; only where a vertex has several gaps are the fans put in
angular order around the wound normal (taken from the faces at the vertex, else spread from
its neighbours). Following gap after gap is a permutation of the free half-edges; its short,
simple, near-planar orbits are the missing faces, unless they fold over their neighbours (the
rim of an open patch) or outline a hole of a triangle mesh (see ``holes``). Vectorised: every
orbit is followed for at most ``max_sides`` steps at once, and only the end points of edges
still short of two faces are looked at.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lato2.topology.graph import Graph
from lato2.topology.orient import corner_normals
from lato2.topology.rotation import tangent_angles, unit
from lato2.topology.select import Candidates, nonplanarity, polygon_normals

SPREAD_STEPS = 4  # rings over which a wound normal spreads to vertices without faces


def wound_normals(x: np.ndarray, g: Graph, faces: Candidates, verts: np.ndarray) -> np.ndarray:
    """[len(verts),3] unit normal of the wound faces at ``verts``; at a vertex without faces
    the sum over its neighbours' (spread up to ``SPREAD_STEPS`` rings), else zero."""
    near = np.zeros(g.num_vertices, bool)
    near[verts] = True
    rings = [verts]
    for _ in range(SPREAD_STEPS):
        nb = np.unique(g.nbr[g.star(rings[-1])[0]])
        rings.append(nb[~near[nb]])
        near[rings[-1]] = True
    n = unit(corner_normals(faces, x, near))
    for ring in rings[-2::-1]:  # outermost first: each ring borrows from the one beyond
        empty = ring[~n[ring].any(1)]
        if len(empty):
            idx, ptr = g.star(empty)
            grp = np.repeat(np.arange(len(empty)), np.diff(ptr))
            sums = np.stack([np.bincount(grp, n[g.nbr[idx], k], len(empty)) for k in range(3)])
            n[empty] = unit(sums.T)
    return n[verts]


def _chain_tails(link: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Last index reached from each index along ``link`` (-1 = none), by pointer doubling;
    and whether it was reached (False inside a closed fan)."""
    idx = np.arange(len(link))
    ptr = np.where(link >= 0, link, idx)
    for _ in range(64):
        nxt = ptr[ptr]
        if (nxt == ptr).all():
            break
        ptr = nxt
    return ptr, link[ptr] < 0


@dataclass(frozen=True)
class Gaps:
    """Per slot ``v -> u`` whose half-edge ``u -> v`` is free (else -1 / False): ``step``, the
    slot ``w -> v`` of the next free half-edge ``v -> w`` of the same missing face; ``sure``,
    that ``v`` has a single gap, so no angular order was needed; ``across``, the face on the
    other side of the edge (the one walking ``v -> u``)."""

    step: np.ndarray  # [2E] int64
    sure: np.ndarray  # [2E] bool
    across: np.ndarray  # [2E] int64


def find_gaps(x: np.ndarray, g: Graph, faces: Candidates) -> Gaps:
    """The gaps the wound ``faces`` leave (see ``Gaps``); none at a vertex whose faces are not
    an edge-manifold, consistently wound fan set. Only the end points of edges with fewer than
    two faces can have gaps, so only they are looked at."""
    ns = len(g.src)
    out = np.full(ns, -1, np.int64)
    sure = np.zeros(ns, bool)
    across = np.full(ns, -1, np.int64)
    if ns == 0 or not len(faces):
        return Gaps(out, sure, across)
    prv, nxt = faces.neighbours()
    eid = g.edge_id(faces.verts, nxt)
    use = np.bincount(eid[eid >= 0], minlength=g.num_edges)
    active = np.zeros(g.num_vertices, bool)
    active[g.edges[use < 2].reshape(-1)] = True
    at = np.flatnonzero(active[faces.verts])
    v = faces.verts[at]
    sp, sq = g.slot(v, prv[at]), g.slot(v, nxt[at])
    ok = (sp >= 0) & (sq >= 0)
    sp, sq = sp[ok], sq[ok]
    across[sq] = np.repeat(np.arange(len(faces)), faces.size)[at[ok]]
    # a face with corner (p, v, q) fills the wedge from q counter-clockwise to p
    link = np.full(ns, -1, np.int64)
    link[sq] = sp
    bad = np.zeros(g.num_vertices, bool)  # a slot in two wedges: not an edge-manifold fan
    bad[g.src[np.flatnonzero(np.bincount(sq, minlength=ns) > 1)]] = True
    bad[g.src[np.flatnonzero(np.bincount(sp, minlength=ns) > 1)]] = True
    has_in = np.zeros(ns, bool)
    has_in[sp] = True
    idx, _ = g.star(np.flatnonzero(active & ~bad))
    loc = np.full(ns, -1, np.int64)
    loc[idx] = np.arange(len(idx))
    lk = link[idx]
    tail_l, reached = _chain_tails(np.where(lk >= 0, loc[np.maximum(lk, 0)], -1))
    keep = ~has_in[idx] & reached
    head, tail = idx[keep], idx[tail_l[keep]]
    if not len(head):
        return Gaps(out, sure, across)
    v = g.src[head]
    count = np.bincount(v, minlength=g.num_vertices)
    multi = np.flatnonzero(count > 1)
    ang = np.zeros(len(head))
    if len(multi):  # only vertices with several gaps need an angular order
        normal = np.zeros((g.num_vertices, 3))
        normal[multi] = wound_normals(x, g, faces, multi)
        m = count[v] > 1
        ang[m] = tangent_angles(unit(x[g.nbr[head[m]]] - x[v[m]]), v[m], normal)
        drop = m & ~normal[v].any(1)
        head, tail, v, ang = head[~drop], tail[~drop], v[~drop], ang[~drop]
    order = np.lexsort((ang, v))
    head, tail, v = head[order], tail[order], v[order]
    start = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])
    cnt = np.diff(np.r_[start, len(v)])
    pos = np.arange(len(v))
    first, last = np.repeat(start, cnt), np.repeat(start + cnt - 1, cnt)
    before = np.where(pos > first, pos - 1, last)  # the fan clockwise before, cyclically
    w_slot = tail[before]
    out[head] = g.slot(g.nbr[w_slot], g.src[w_slot])
    sure[head] = np.repeat(cnt == 1, cnt)
    return Gaps(out, sure, across)


def free_orbits(
    x: np.ndarray,
    g: Graph,
    faces: Candidates,
    max_sides: int,
    max_nonplanarity: float,
    min_sides: int = 3,
    fold_cos: float = -0.5,
) -> tuple[Candidates, np.ndarray]:
    """Orbits of ``min_sides``..``max_sides`` free half-edges of ``g`` that are simple cycles
    with non-planarity at most ``max_nonplanarity``, wound like the faces around them; and
    whether each was traced through single-gap vertices only (sure). An orbit whose normal
    opposes its neighbour faces' (mean cosine below ``fold_cos``) would fold over them: it
    is the rim of an open patch (a boundary), not a face."""
    gaps = find_gaps(x, g, faces)
    step, sure = gaps.step, gaps.sure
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
    blocks, sure_blocks, across_blocks = [], [], []
    for k in np.unique(length[ok]):
        pick = ok & (length == k)
        rows = g.src[w[pick, :k]]
        srt = np.sort(rows, 1)
        simple = (srt[:, 1:] != srt[:, :-1]).all(1)
        blocks.append(rows[simple])
        sure_blocks.append(all_sure[pick][simple])
        across_blocks.append(gaps.across[w[pick, :k][simple]].reshape(-1))
    c = Candidates.from_blocks(blocks)
    if not len(c):
        return c, np.zeros(0, bool)
    nb = np.concatenate(across_blocks)  # the face across each orbit edge, in corner order
    has = nb >= 0
    fid = np.repeat(np.arange(len(c)), c.size)
    used, inv = np.unique(nb[has], return_inverse=True)
    cos = np.einsum(
        "ij,ij->i", polygon_normals(x, c)[fid[has]], polygon_normals(x, faces.subset(used))[inv]
    )
    cnt = np.bincount(fid[has], minlength=len(c))
    mean_cos = np.bincount(fid[has], cos, len(c)) / np.maximum(cnt, 1)
    good = (nonplanarity(x, c) <= max_nonplanarity) & ((cnt == 0) | (mean_cos >= fold_cos))
    sure_c = np.concatenate(sure_blocks)
    return c.subset(np.flatnonzero(good)), sure_c[good]
