"""Closing the holes the T-Flow leaves: boundary loops, bridged across parts, filled with
minimum-area triangles.

The T-Flow regenerates an edit's junction (`lato2.edit.merge`) and connects a generated
vertex set, but at CPU scale its faces cover too little (its face F1: docs/results.md), so
a stitched seam, a transformed part's transition or a generated surface stays open. This is
the classical repair that a user would otherwise run by hand afterwards; `repair` (in this
package) runs it: editing only on loops that touch the edited vertices, reporting its faces
apart from the T-Flow's; generation on every loop.

- `boundary_loops`: the simple loops of edges that one face only has, wound as most of
  their faces wind them.
- `bridge_loops`: two loops of different parts (the halves of a cut, facing each other) are
  joined at their closest vertex pair into one loop, which a triangulation then closes into
  a band instead of capping each half.
- `fill_loop`: the minimum-area triangulation of a loop (dynamic programming over its
  diagonals, O(n^3)); its triangles wind against the loop, so they agree with the faces
  around it.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

import numpy as np

from lato2.mesh.polymesh import flat_half_edges


def boundary_loops(polygons: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The simple loops of boundary edges (an edge of one polygon only), each as its vertex
    sequence, walked the way most of its edges' polygons wind them.

    The walk follows undirected edges: a generated mesh is not wound consistently
    everywhere (its parts that meet at a vertex only get an orientation by their normals),
    and a walk along half-edges stops wherever two neighbouring faces disagree; on 37
    generated dev surfaces two thirds of the boundary edges were on no loop that way. Every
    vertex has an even number of boundary edges (each face at a vertex brings two of its
    edges), so the edges split into closed walks; a walk that comes back to a vertex it has
    passed (a vertex where loops touch) gives that sub-loop off at once, so every loop is
    simple. At such a vertex the edge leaving along the winding is taken first."""
    he = half_edges(polygons)
    n = int(he.max()) + 1 if len(he) else 1
    key = he.min(1) * n + he.max(1)
    _, inv, count = np.unique(key, return_inverse=True, return_counts=True)
    edges = [(a, b) for a, b in he[(count[inv] == 1) & (he[:, 0] != he[:, 1])].tolist()]
    at: dict[int, list[int]] = defaultdict(list)  # vertex -> its boundary edges, leaving first
    for k, (a, b) in enumerate(edges):
        at[a].insert(0, k)
        at[b].append(k)
    along = set(edges)
    used = [False] * len(edges)
    loops = []
    for k0, (a0, b0) in enumerate(edges):
        if used[k0]:
            continue
        used[k0] = True
        path, pos, v = [a0], {a0: 0}, b0
        while True:
            if v in pos:  # a loop closed: give it off, go on from v
                p = pos[v]
                if len(path) - p >= 3:
                    loops.append(_wind(path[p:], along))
                for u in path[p + 1 :]:
                    del pos[u]
                del path[p + 1 :]
            else:
                pos[v] = len(path)
                path.append(v)
            nxt = next((k for k in at[v] if not used[k]), None)
            if nxt is None:
                break
            used[nxt] = True
            a, b = edges[nxt]
            v = b if a == v else a
    return loops


def _wind(loop: list[int], along: set[tuple[int, int]]) -> np.ndarray:
    """``loop`` as an array, reversed when more of its edges run against their polygon's
    winding (``along``: the boundary half-edges as the polygons wind them) than along it."""
    nxt = loop[1:] + loop[:1]
    agree = sum((a, b) in along for a, b in zip(loop, nxt, strict=True))
    out = np.asarray(loop, np.int64)
    return out if 2 * agree >= len(loop) else out[::-1].copy()


def bridge_loops(vertices: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """One loop from loops ``a`` and ``b``: a, from its vertex closest to b, around to itself,
    over to that vertex of b, around b, and back. Facing rings of two halves wind in
    opposite senses along their common axis, so the joined loop outlines the band between
    them."""
    d = np.linalg.norm(vertices[a][:, None] - vertices[b][None], axis=-1)
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    ra, rb = np.roll(a, -int(i)), np.roll(b, -int(j))
    return np.concatenate([ra, ra[:1], rb, rb[:1]])


def _area(x: np.ndarray, i: np.ndarray, k: np.ndarray, j: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(np.cross(x[k] - x[i], x[j] - x[i]), axis=-1)


def fill_loop(
    vertices: np.ndarray,
    loop: np.ndarray,
    labels: np.ndarray | None = None,
    taken: np.ndarray | None = None,
) -> list[np.ndarray]:
    """Minimum-area triangles ``[3]`` over the polygon ``loop`` (vertex indices), wound
    against it; zero-area triangles (at a bridge's repeated vertex) are dropped.

    ``taken``: the mesh's edges as sorted keys ``min * V + max`` (`edge_keys`); no diagonal
    may be one (it would put that edge in a third face). ``labels`` (one per loop vertex:
    the input, or moved/unmoved) first restrict the diagonals to pairs of different labels,
    which makes a band between the two sides (a zipper) rather than caps over each side: a
    cap has less area than a band, so area alone would choose it. When no such
    triangulation exists (three or more runs of labels), the unrestricted one is taken."""
    loop = np.asarray(loop, np.int64)
    if len(loop) < 3:
        return []
    x = np.asarray(vertices, np.float64)[loop]
    n = len(loop)
    allowed = np.ones((n, n), bool)
    if taken is not None and len(taken):
        key = np.minimum.outer(loop, loop) * len(vertices) + np.maximum.outer(loop, loop)
        at = np.clip(np.searchsorted(taken, key), 0, len(taken) - 1)
        allowed &= taken[at] != key
    if labels is not None:
        labels = np.asarray(labels)
        cross = allowed & (labels[:, None] != labels[None, :])
        tris = _triangulate(x, loop, cross)
        if tris is not None:
            return tris
    return _triangulate(x, loop, allowed) or []


def half_edges(polygons: Sequence[np.ndarray]) -> np.ndarray:
    """``[sum sides, 2]`` each polygon's directed edges ``a -> b`` in winding order, polygons
    concatenated (one vectorised pass, whatever the polygons' sizes)."""
    if not len(polygons):
        return np.zeros((0, 2), np.int64)
    flat = np.concatenate([np.asarray(q, np.int64).reshape(-1) for q in polygons])
    size = np.fromiter((len(q) for q in polygons), np.int64, len(polygons))
    return flat_half_edges(flat, size)


def polygon_edge_keys(polygons: Sequence[np.ndarray], num_vertices: int) -> np.ndarray:
    """Each polygon's edges in winding order, polygons concatenated, as undirected keys
    ``min * V + max`` (repeats kept: a count per key is the number of faces on the edge)."""
    e = half_edges(polygons)
    return e.min(1) * num_vertices + e.max(1)


def edge_keys(polygons: Sequence[np.ndarray], num_vertices: int) -> np.ndarray:
    """The polygons' undirected edges as sorted unique keys ``min * V + max``."""
    return np.unique(polygon_edge_keys(polygons, num_vertices))


def _triangulate(x: np.ndarray, loop: np.ndarray, allowed: np.ndarray) -> list | None:
    """The DP of `fill_loop` over the diagonals that ``allowed [n,n]`` permits (the closing
    edge 0 - n-1 is the loop's own); None when they leave no triangulation. One vectorised
    step per diagonal length: O(n^3) work, O(n) Python steps."""
    n = len(loop)
    cost = np.zeros((n, n))
    split = np.zeros((n, n), np.int64)
    for gap in range(2, n):
        i = np.arange(n - gap)
        j = i + gap
        k = i[:, None] + np.arange(1, gap)[None, :]  # [m, gap-1] the apex of each triangle
        c = cost[i[:, None], k] + cost[k, j[:, None]]
        c = c + _area(
            x, np.broadcast_to(i[:, None], k.shape), k, np.broadcast_to(j[:, None], k.shape)
        )
        arg = np.argmin(c, axis=1)
        best = c[np.arange(len(i)), arg]
        ok = allowed[i, j] | ((i == 0) & (j == n - 1))
        cost[i, j] = np.where(ok, best, np.inf)
        split[i, j] = k[np.arange(len(i)), arg]
    if not np.isfinite(cost[0, n - 1]):
        return None
    tris, stack = [], [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        k = int(split[i, j])
        t = loop[[i, j, k]]  # reversed against the loop's i -> k -> j
        if len(np.unique(t)) == 3:
            tris.append(t)
        stack += [(i, k), (k, j)]
    return tris


def holes_only(
    loops: list[np.ndarray], open_at: np.ndarray | None, share: float = 0.5
) -> list[np.ndarray]:
    """The ``loops`` that are holes: all of them, unless ``open_at`` (a mask per vertex: on
    the condition's own boundary, `lato2.topology.point_boundary`) marks at least ``share``
    of a loop's vertices, which makes the loop an open sheet's rim; rims are left out.
    ``share`` 0 (or no mask) leaves every loop in."""
    if open_at is None or share <= 0:
        return loops
    return [lp for lp in loops if open_at[lp].mean() < share]


def close_holes(
    vertices: np.ndarray,
    polygons: Sequence[np.ndarray],
    region: np.ndarray,
    parts: np.ndarray | None = None,
    max_loop: int = 256,
    bridge: bool = True,
    quads: bool = True,
    open_at: np.ndarray | None = None,
    open_share: float = 0.5,
) -> list[list[np.ndarray]]:
    """New faces that close the boundary loops touching the vertex mask ``region``, one list
    per loop (so that a caller can accept or refuse each loop's fill): triangles, except
    that with ``quads`` a 4-edge hole whose neighbours are at least half quads (or larger)
    becomes one quad, the missing face of a quad mesh, and on a triangle mesh two triangles.

    With ``parts`` (a label per vertex: the input when stitching, moved or not when
    transforming), the fill prefers diagonals across parts (`fill_loop`), and with
    ``bridge`` loops made of one part each are first bridged pairwise, the closest pair
    first, so that the two sides of a seam that nothing joins close into one band. Bridging
    also joins a small hole inside one part to one in the other, whose band then cuts the
    surface, so `lato2.edit` leaves it off by default (`edit.close.bridge`). Loops longer than
    ``max_loop`` are left open (an outer boundary, not a hole), and so are the rims that
    ``open_at`` marks (`holes_only`: an open sheet's own boundary; None: none)."""
    v = np.asarray(vertices, np.float64)
    region = np.asarray(region, bool)
    loops = [lp for lp in boundary_loops(polygons) if region[lp].any()]
    loops = holes_only(loops, open_at, open_share)
    if parts is not None:
        parts = np.asarray(parts)
        if bridge:
            loops = _bridge_parts(v, loops, parts)
    taken = edge_keys(polygons, len(v))
    quad_side = _quad_neighbours(polygons, len(v)) if quads else None
    fills = []
    for lp in loops:
        if len(lp) > max_loop:
            continue
        if quad_side is not None and len(lp) == 4:
            keys = polygon_edge_keys([lp], len(v)).tolist()
            if 2 * sum(quad_side.get(k, False) for k in keys) >= 4:
                fills.append([lp[::-1].copy()])  # wound against the loop, as fill_loop's
                continue
        fills.append(fill_loop(v, lp, None if parts is None else parts[lp], taken))
    return [f for f in fills if f]


def _quad_neighbours(polygons: Sequence[np.ndarray], n: int) -> dict[int, bool]:
    """Edge key ``min * n + max`` -> whether a polygon of four or more sides has it."""
    key = polygon_edge_keys(polygons, n)
    big = np.repeat([len(p) >= 4 for p in polygons], [len(p) for p in polygons])
    uniq, inv = np.unique(key, return_inverse=True)
    has = np.zeros(len(uniq), bool)
    np.logical_or.at(has, inv, big)
    return dict(zip(uniq.tolist(), has.tolist(), strict=True))


def _bridge_parts(v: np.ndarray, loops: list[np.ndarray], parts: np.ndarray) -> list[np.ndarray]:
    """Join loops of different single parts, nearest pair first, until none is left."""
    loops = list(loops)
    while True:
        single = [k for k, lp in enumerate(loops) if len(np.unique(parts[lp])) == 1]
        best = None
        for x, a in enumerate(single):
            for b in single[x + 1 :]:
                if parts[loops[a][0]] == parts[loops[b][0]]:
                    continue
                d = np.linalg.norm(v[loops[a]][:, None] - v[loops[b]][None], axis=-1).min()
                if best is None or d < best[0]:
                    best = (d, a, b)
        if best is None:
            return loops
        _, a, b = best
        joined = bridge_loops(v, loops[a], loops[b])
        loops = [lp for k, lp in enumerate(loops) if k not in (a, b)] + [joined]
