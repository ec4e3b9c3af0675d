"""Geometry and connectivity checks: what a generated mesh must pass before it is written."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from lato2.mesh.polymesh import PolyMesh

MIN_TRIANGLE_AREA = 1e-9  # in the unit cube, after normalisation
MIN_VERTEX_GAP = 1e-6  # below this two vertices count as duplicates (OBJ keeps 9 digits)


def fan_triangle_areas(mesh: PolyMesh) -> np.ndarray:
    """Area of every fan triangle: a polygon is non-degenerate when all of its are positive."""
    tris, _ = mesh.triangulate()
    p = mesh.vertices[tris]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def edge_index(mesh: PolyMesh) -> tuple[np.ndarray, np.ndarray]:
    """(``mesh.edges()`` [E,2], the edge id of every half-edge in ``half_edges()`` order)."""
    edges = mesh.edges()
    he = np.sort(mesh.half_edges(), axis=1)
    n = mesh.num_vertices
    return edges, np.searchsorted(edges[:, 0] * n + edges[:, 1], he[:, 0] * n + he[:, 1])


def edge_use(mesh: PolyMesh) -> np.ndarray:
    """[E] number of polygon sides on each edge of ``mesh.edges()`` (2 = interior manifold)."""
    edges, ids = edge_index(mesh)
    return np.bincount(ids, minlength=len(edges))


def is_consistently_oriented(mesh: PolyMesh) -> bool:
    """No directed half-edge appears twice: neighbours traverse their shared edge oppositely."""
    he = mesh.half_edges()
    return len(np.unique(he, axis=0)) == len(he)


def signed_volume(mesh: PolyMesh) -> float:
    """Enclosed volume of a closed mesh; positive when faces wind outward."""
    tris, _ = mesh.triangulate()
    p = mesh.vertices[tris]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def has_duplicate_vertices(mesh: PolyMesh, gap: float = MIN_VERTEX_GAP) -> bool:
    return bool(cKDTree(mesh.vertices).query_pairs(gap))


def problem(mesh: PolyMesh) -> str | None:
    """Why ``mesh`` is unusable as training data, or None when it is clean."""
    if mesh.num_faces == 0:
        return "no faces"
    if not np.all(np.isfinite(mesh.vertices)):
        return "non-finite vertices"
    if fan_triangle_areas(mesh).min() <= MIN_TRIANGLE_AREA:
        return "degenerate (near zero-area) face"
    if has_duplicate_vertices(mesh):
        return "duplicate vertices"
    if edge_use(mesh).max() > 2:
        return "non-manifold edge"
    if np.unique(mesh.face_index).size != mesh.num_vertices:
        return "unreferenced vertices"
    return None


def sheared_quad_share(mesh: PolyMesh) -> float:
    """Share of the quads whose shorter diagonal is shorter than their longest side (0 when
    there are none). Such a quad is sheared past half an edge: its vertices sit on a lattice
    whose natural edges are other ones, so no model that sees only the vertices can tell its
    connectivity (docs/experiments.md). A warp must not make many of them."""
    start = mesh.face_offsets[:-1][mesh.face_size == 4]
    if len(start) == 0:
        return 0.0
    p = mesh.vertices[mesh.face_index[start[:, None] + np.arange(4)]]  # [Q,4,3]
    side = np.linalg.norm(p - np.roll(p, -1, axis=1), axis=2).max(1)
    diag = np.minimum(
        np.linalg.norm(p[:, 0] - p[:, 2], axis=1), np.linalg.norm(p[:, 1] - p[:, 3], axis=1)
    )
    return float(np.mean(diag < side))
