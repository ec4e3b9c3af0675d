"""Closing the holes an edit leaves: boundary loops, bridged across parts, filled with
minimum-area triangles.

The T-Flow regenerates an edit's junction (`lato2.edit.merge`), but at CPU scale its faces
cover too little of it (val face F1 0.28), so a stitched seam or a transformed part's
transition stays open. This is the classical repair that a user would otherwise run by hand
afterwards; `lato2.edit` runs it only on loops that touch the edited vertices, and reports
its faces apart from the T-Flow's.

- `boundary_loops`: the oriented loops of half-edges that no other face shares.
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


def boundary_loops(polygons: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Loops of boundary half-edges ``a -> b`` (as each polygon winds them; an edge used by
    one polygon only), each as its vertex sequence. A vertex where several loops meet is
    left through its first unused outgoing half-edge."""
    count: dict[tuple[int, int], int] = defaultdict(int)
    half = []
    for p in polygons:
        p = np.asarray(p, np.int64)
        for a, b in zip(p.tolist(), np.roll(p, -1).tolist(), strict=True):
            count[(min(a, b), max(a, b))] += 1
            half.append((a, b))
    out: dict[int, list[int]] = defaultdict(list)
    for a, b in half:
        if count[(min(a, b), max(a, b))] == 1:
            out[a].append(b)
    loops = []
    for start in sorted(out):
        while out[start]:
            loop, v = [start], out[start].pop(0)
            while v != start and out[v]:
                loop.append(v)
                v = out[v].pop(0)
            if v == start and len(loop) >= 3:
                loops.append(np.asarray(loop, np.int64))
    return loops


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
    vertices: np.ndarray, loop: np.ndarray, labels: np.ndarray | None = None
) -> list[np.ndarray]:
    """Minimum-area triangles ``[3]`` over the polygon ``loop`` (vertex indices), wound
    against it; zero-area triangles (at a bridge's repeated vertex) are dropped.

    ``labels`` (one per loop vertex: the input, or moved/unmoved) first restrict the
    diagonals to pairs of different labels, which makes a band between the two sides (a
    zipper) rather than caps over each side: a cap has less area than a band, so area
    alone would choose it. When no such triangulation exists (three or more runs of
    labels), the unrestricted one is taken."""
    loop = np.asarray(loop, np.int64)
    if len(loop) < 3:
        return []
    x = np.asarray(vertices, np.float64)[loop]
    if labels is not None:
        tris = _triangulate(x, loop, np.asarray(labels))
        if tris is not None:
            return tris
    return _triangulate(x, loop, None) or []


def _triangulate(x: np.ndarray, loop: np.ndarray, labels: np.ndarray | None) -> list | None:
    """The DP of `fill_loop`; None when ``labels`` leave no triangulation."""
    n = len(loop)
    cost = np.zeros((n, n))
    split = np.zeros((n, n), np.int64)
    for gap in range(2, n):
        i = np.arange(n - gap)
        j = i + gap
        best = np.full(len(i), np.inf)
        arg = np.zeros(len(i), np.int64)
        for off in range(1, gap):
            k = i + off
            c = cost[i, k] + cost[k, j] + _area(x, i, k, j)
            take = c < best
            best[take], arg[take] = c[take], k[take]
        if labels is not None:  # a diagonal (not the closing edge 0 - n-1) across labels only
            same = (labels[i] == labels[j]) & ~((i == 0) & (j == n - 1))
            best[same] = np.inf
        cost[i, j], split[i, j] = best, arg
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


def close_holes(
    vertices: np.ndarray,
    polygons: Sequence[np.ndarray],
    region: np.ndarray,
    parts: np.ndarray | None = None,
    max_loop: int = 256,
) -> list[list[np.ndarray]]:
    """New triangles that close the boundary loops touching the vertex mask ``region``, one
    list per loop (so that a caller can accept or refuse each loop's fill).

    With ``parts`` (a label per vertex: the input when stitching, moved or not when
    transforming), loops made of one part each are first bridged pairwise, the closest
    pair first, so that the two sides of a seam close into one band, and the fill prefers
    diagonals across parts (`fill_loop`). Loops longer than ``max_loop`` are left open (an
    outer boundary, not a hole)."""
    v = np.asarray(vertices, np.float64)
    region = np.asarray(region, bool)
    loops = [lp for lp in boundary_loops(polygons) if region[lp].any()]
    if parts is not None:
        parts = np.asarray(parts)
        loops = _bridge_parts(v, loops, parts)
    fills = [
        fill_loop(v, lp, None if parts is None else parts[lp])
        for lp in loops
        if len(lp) <= max_loop
    ]
    return [f for f in fills if f]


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
