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


def _unit(x: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 0, n, 1.0)


def _candidate_normals(g: Graph, u: np.ndarray) -> list[np.ndarray]:
    """Least-variance direction of the unit edge directions (right on flat and saddle stars),
    the mean edge direction (right on sharp tips and on the rim of a thin sheet, where the
    least-variance direction lies in the surface), and the two other principal axes."""
    v = g.num_vertices
    deg = np.maximum(g.degree, 1).astype(np.float64)
    mean = np.stack([np.bincount(g.src, u[:, k], v) for k in range(3)], 1) / deg[:, None]
    outer = u[:, :, None] * u[:, None, :]
    cov = (
        np.stack(
            [np.bincount(g.src, outer[:, i, j], v) for i in range(3) for j in range(3)], 1
        ).reshape(v, 3, 3)
        / deg[:, None, None]
    )
    cov -= mean[:, :, None] * mean[:, None, :]
    _, vecs = np.linalg.eigh(cov)
    pca = vecs[:, :, 0]
    fallback = np.where(np.linalg.norm(mean, axis=1, keepdims=True) > 1e-9, mean, pca)
    return [pca, _unit(fallback), vecs[:, :, 1], vecs[:, :, 2]]


def _angles(u: np.ndarray, src: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Angle of each slot's direction in a tangent basis of its source vertex."""
    axis = np.where(np.abs(normal[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = _unit(np.cross(normal, axis))
    e2 = np.cross(normal, e1)
    return np.arctan2(np.einsum("ij,ij->i", u, e2[src]), np.einsum("ij,ij->i", u, e1[src]))


def _order(g: Graph, ang: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slots sorted by (vertex, angle), and the smallest angular gap at each vertex."""
    order = np.argsort(g.src + (ang + np.pi) / (2 * np.pi + 1e-6), kind="stable")
    a = ang[order]
    start = g.indptr[:-1]
    deg = g.degree
    gap = np.full(len(a), np.inf)
    if len(a):
        gap[:-1] = np.diff(a)
        last = g.indptr[1:] - 1
        has = deg >= 2
        gap[last[has]] = 2 * np.pi + a[start[has]] - a[last[has]]
    min_gap = np.full(g.num_vertices, np.inf)
    nz = deg > 0
    if nz.any():
        min_gap[nz] = np.minimum.reduceat(gap, start[nz])
    return order, min_gap


def _successor(g: Graph, order: np.ndarray) -> np.ndarray:
    nxt = np.arange(1, len(order) + 1)
    has = g.degree > 0
    nxt[(g.indptr[1:] - 1)[has]] = g.indptr[:-1][has]
    succ = np.empty(len(order), np.int64)
    succ[order] = order[nxt] if len(order) else order
    return succ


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
    ``prev`` only its normals and ``normal`` compete (a cheap refinement pass).
    """
    x = np.asarray(vertices, dtype=np.float64)
    u = _unit(x[g.nbr] - x[g.src])
    nv, ns = g.num_vertices, len(g.src)
    if prev is None:
        cands = _candidate_normals(g, u) + [np.broadcast_to(a, (nv, 3)) for a in AXES]
    else:
        cands = [prev.normal]
    if normal is not None:
        given = np.linalg.norm(normal, axis=1) > 1e-12
        cands.append(np.where(given[:, None], _unit(normal), cands[0]))
    best = np.full(nv, -np.inf)
    chosen = np.zeros((nv, 3))
    slots = np.arange(ns)
    for cand in cands:
        order, gap = _order(g, _angles(u, g.src, cand))
        merit = np.minimum(gap, 2 * np.pi) / (2 * np.pi + 1)
        if corners is not None and len(corners):
            succ = _successor(g, order)
            ca, cb = corners[:, 0], corners[:, 1]
            hit = (succ[ca] == cb) | (succ[cb] == ca)
            merit = merit + np.bincount(g.src[ca], hit, nv)
        better = merit > best + 1e-12
        chosen[better] = cand[better]
        best = np.maximum(best, merit)
    order, _ = _order(g, _angles(u, g.src, chosen))
    succ = _successor(g, order)
    pred = np.empty_like(succ)
    pred[succ] = slots
    return Rotation(succ, pred, chosen)


def is_wedge(rot: Rotation, slot_a: np.ndarray, slot_b: np.ndarray) -> np.ndarray:
    """True where slots ``a`` and ``b`` (same source vertex, -1 = missing) are consecutive."""
    ok = (slot_a >= 0) & (slot_b >= 0)
    sa, sb = np.maximum(slot_a, 0), np.maximum(slot_b, 0)
    return ok & ((rot.succ[sa] == sb) | (rot.succ[sb] == sa))
