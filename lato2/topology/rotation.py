"""Rotation system: the angular order of each vertex's neighbours around a local normal.

A face of an embedded mesh fills a *wedge* at each of its corners: its two corner neighbours
are consecutive in that order. This is what tells a real face from a spurious cycle (the big
triangle of a tetrahedron-like patch has the fourth vertex inside its wedge at every corner).
The normal's sign is arbitrary per vertex; "consecutive" does not depend on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lato2.topology.graph import Graph


@dataclass(frozen=True)
class Rotation:
    """``succ[s]``: the slot after slot ``s`` (same source vertex) in angular order."""

    succ: np.ndarray  # [2E] int64
    pred: np.ndarray  # [2E] int64
    normal: np.ndarray  # [V,3] float64, unit, arbitrary sign
    settled: np.ndarray  # [V] bool: no other normal can order this vertex better


def unit(x: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 0, n, 1.0)


def _candidate_normals(g: Graph, u: np.ndarray) -> list[np.ndarray]:
    """Least-variance direction of the unit edge directions (right on flat and saddle stars),
    the mean edge direction (right on sharp tips and on the rim of a thin sheet, where the
    least-variance direction lies in the surface), and the two other principal axes."""
    v = g.num_vertices
    deg = np.maximum(g.degree, 1).astype(np.float64)
    mean = np.stack([np.bincount(g.src, u[:, k], v) for k in range(3)], 1) / deg[:, None]
    cov = np.empty((v, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            cov[:, i, j] = cov[:, j, i] = np.bincount(g.src, u[:, i] * u[:, j], v) / deg
    cov -= mean[:, :, None] * mean[:, None, :]
    _, vecs = np.linalg.eigh(cov)
    pca = vecs[:, :, 0]
    fallback = np.where(np.linalg.norm(mean, axis=1, keepdims=True) > 1e-9, mean, pca)
    return [pca, unit(fallback), vecs[:, :, 1], vecs[:, :, 2]]


def tangent_angles(u: np.ndarray, src: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Angle of each direction ``u`` in a tangent basis of ``normal[src]`` (counter-clockwise
    seen from the normal's tip)."""
    axis = np.where(np.abs(normal[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = unit(np.cross(normal, axis))
    e2 = np.cross(normal, e1)
    return np.arctan2(np.einsum("ij,ij->i", u, e2[src]), np.einsum("ij,ij->i", u, e1[src]))


def _sort_star(ang: np.ndarray, ptr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Successor (local index) of each slot in angular order within its vertex group, and the
    smallest angular gap per group."""
    deg = np.diff(ptr)
    grp = np.repeat(np.arange(len(deg)), deg)
    order = np.argsort(grp + (ang + np.pi) / (2 * np.pi + 1e-6), kind="stable")
    a = ang[order]
    has = deg > 0
    first, last = ptr[:-1][has], ptr[1:][has] - 1
    gap = np.full(len(a), np.inf)
    if len(a):
        gap[:-1] = np.diff(a)
        gap[last] = 2 * np.pi + a[first] - a[last]
    min_gap = np.full(len(deg), np.inf)
    if has.any():
        min_gap[has] = np.minimum.reduceat(gap, first)
    nxt = np.arange(1, len(a) + 1)
    nxt[last] = first
    succ = np.empty(len(a), np.int64)
    succ[order] = order[nxt]
    return succ, min_gap


AXES = np.eye(3)


def build_rotation(
    vertices: np.ndarray,
    g: Graph,
    corners: np.ndarray | None = None,
    normal: np.ndarray | None = None,
    prev: Rotation | None = None,
) -> Rotation:
    """Sort each vertex's neighbours around the best of several candidate normals.

    Candidates: the three principal axes of the unit edge directions, their mean, the
    coordinate axes (hard-surface art is often axis-aligned) and ``normal`` (e.g. from the
    faces found so far; zero rows are ignored). Per vertex the winner is the one whose wedges
    are most often corners of a candidate cycle (``corners``: unique slot pairs ``[C,2]``),
    ties broken by the largest smallest angular gap between projected neighbours. With
    ``prev`` only its normals and ``normal`` compete, on the vertices ``prev`` left
    unsettled (a cheap refinement pass). A vertex settles once every one of its wedges is a
    corner (nothing can beat that) or when it has at most three neighbours (every order is
    then equally good), so the later candidates are only tried on the few hard vertices.
    """
    x = np.asarray(vertices, dtype=np.float64)
    u = unit(x[g.nbr] - x[g.src])
    nv, ns = g.num_vertices, len(g.src)
    if prev is None:
        cands = _candidate_normals(g, u) + [np.broadcast_to(a, (nv, 3)) for a in AXES]
    else:
        cands = [prev.normal]
    if normal is not None:
        given = np.linalg.norm(normal, axis=1) > 1e-12
        cands.append(np.where(given[:, None], unit(normal), cands[0]))
    corners = np.zeros((0, 2), np.int64) if corners is None else corners
    deg = g.degree
    wedges = np.where(deg >= 3, deg, np.minimum(deg, 1))
    best = np.full(nv, -np.inf)
    if prev is None:
        chosen, succ, todo = np.zeros((nv, 3)), np.arange(ns), np.flatnonzero(deg > 0)
    else:
        chosen, succ = prev.normal.copy(), prev.succ.copy()
        todo = np.flatnonzero(~prev.settled & (deg > 0))
    settled = np.ones(nv, bool)
    settled[todo] = False
    loc = np.full(ns, -1, np.int64)
    for cand in cands:
        if not len(todo):
            break
        idx, ptr = g.star(todo)
        loc[idx] = np.arange(len(idx))
        succ_l, gap = _sort_star(tangent_angles(u[idx], g.src[idx], cand), ptr)
        ca, cb = loc[corners[:, 0]], loc[corners[:, 1]]
        inside = (ca >= 0) & (cb >= 0)
        ca, cb = ca[inside], cb[inside]
        hit = (succ_l[ca] == cb) | (succ_l[cb] == ca)
        grp = np.repeat(np.arange(len(todo)), np.diff(ptr))
        hits = np.bincount(grp[ca], hit, len(todo))
        merit = hits + np.minimum(gap, 2 * np.pi) / (2 * np.pi + 1)
        better = merit > best[todo] + 1e-12
        chosen[todo[better]] = cand[todo[better]]
        best[todo] = np.maximum(best[todo], merit)
        take = better[grp]
        succ[idx[take]] = idx[succ_l[take]]
        loc[idx] = -1
        done = (np.floor(best[todo]) >= wedges[todo]) | (deg[todo] <= 3)
        settled[todo[done]] = True
        todo = todo[~done]
    pred = np.empty_like(succ)
    pred[succ] = np.arange(ns)
    return Rotation(succ, pred, chosen, settled)


def is_wedge(rot: Rotation, slot_a: np.ndarray, slot_b: np.ndarray) -> np.ndarray:
    """True where slots ``a`` and ``b`` (same source vertex, -1 = missing) are consecutive."""
    ok = (slot_a >= 0) & (slot_b >= 0)
    if not rot.succ.size:  # no slots at all (e.g. every edge weak): nothing is a wedge
        return np.zeros(ok.shape, dtype=bool)
    sa, sb = np.maximum(slot_a, 0), np.maximum(slot_b, 0)
    return ok & ((rot.succ[sa] == sb) | (rot.succ[sb] == sa))
