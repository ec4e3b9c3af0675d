"""Holes versus polygons in triangle meshes.

A cycle whose every edge already bounds a chosen triangle is the outline of either a polygon
or a hole, and no local test tells which: a square hole in a triangulated box is as planar
and convex as a quad. The mesh's style does tell: a triangulated mesh (GLB, glTF, scans) has
no quads, so among its cycles only a handful of holes pass as quads, while a polygon mesh
has quads everywhere. Below ``quad_share`` quads among the faces found, the mesh is taken
as a triangle mesh and such outlines stay open.
"""

from __future__ import annotations

import numpy as np

from lato2.topology.select import Candidates


def is_triangle_mesh(faces: Candidates, quad_share: float) -> bool:
    """True when fewer than ``quad_share`` of ``faces`` are quads (and there are faces)."""
    n = len(faces)
    return n > 0 and float((faces.size == 4).sum()) < quad_share * n


def _edge_keys(c: Candidates, num_vertices: int) -> np.ndarray:
    _, nxt = c.neighbours()
    lo, hi = np.minimum(c.verts, nxt), np.maximum(c.verts, nxt)
    return lo * num_vertices + hi


def outlined_by_triangles(polys: Candidates, tris: Candidates, num_vertices: int) -> np.ndarray:
    """[N] bool: every edge of polygon i bounds one of ``tris``."""
    tri_keys = np.unique(_edge_keys(tris, num_vertices))
    keys = _edge_keys(polys, num_vertices)
    pos = np.minimum(np.searchsorted(tri_keys, keys), max(len(tri_keys) - 1, 0))
    hit = tri_keys[pos] == keys if len(tri_keys) else np.zeros(len(keys), bool)
    fid = np.repeat(np.arange(len(polys)), polys.size)
    return np.bincount(fid, ~hit, len(polys)) == 0


def drop_holes(faces: Candidates, num_vertices: int) -> Candidates:
    """``faces`` without the non-triangles whose every edge bounds a triangle of ``faces``."""
    big = faces.size > 3
    if not big.any():
        return faces
    tris = faces.subset(np.flatnonzero(~big))
    polys = np.flatnonzero(big)
    hole = outlined_by_triangles(faces.subset(polys), tris, num_vertices)
    keep = np.ones(len(faces), bool)
    keep[polys[hole]] = False
    return faces.subset(np.flatnonzero(keep))
