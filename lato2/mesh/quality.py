"""The quality report `save_mesh` writes beside every mesh (``<out>.report.json``).

It says what an artist would check before using a mesh: is it one piece, open or closed,
manifold, self-intersecting, full of slivers, quad-dominant, and still where its input was.
It lives in `lato2.mesh` (layer 2), not `lato2.metrics` (layer 3), because `save_mesh`
calls it; so it uses scipy and pymeshlab directly rather than the metrics' samplers.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lato2.mesh.intersect import self_intersecting_faces
from lato2.mesh.manifold import chained_pairs, corner_fans, edge_groups
from lato2.mesh.polymesh import PolyMesh
from lato2.utils.seeding import rng_for

SMALL_ANGLE_DEG = 10.0  # a fan triangle with a corner under this is a sliver
DRIFT_SAMPLES = 20000  # surface points for `surface_drift_*`; deterministic per mesh


def quality_report(mesh: PolyMesh, reference: np.ndarray | None = None) -> dict[str, Any]:
    """Plain ints and floats (None where a value is undefined, e.g. no faces), JSON-ready:

    - ``num_vertices``, ``num_faces``; ``quad_share`` (polygons with 4 sides).
    - ``components``: polygons joined through shared edges (so a bow-tie counts as two).
    - ``boundary_edge_share``: edges of exactly one polygon over all edges (0: closed).
    - ``non_manifold_edges``: edges of more than two polygons; ``non_manifold_vertices``:
      vertices whose polygons form more than one fan around them (every polygon of an
      edge joined, so a vertex on a non-manifold edge alone does not count).
    - ``misoriented_edges``: edges of two polygons that run them the same way.
    - ``self_intersecting_faces``: polygons with a fan triangle that pymeshlab's
      ``compute_selection_by_self_intersections_per_face`` selects, coincident vertices
      welded first (about 0.3 s at 20K triangles, so it is always computed).
    - ``small_angle_share``: fan triangles with a corner under `SMALL_ANGLE_DEG` degrees
      (a triangle of zero area counts as one).
    - with ``reference`` ``[M,3]`` (the input's points, in the same frame): ``drift_mean``,
      ``drift_p99``, the distance of each used *vertex* to its nearest reference point, and
      ``surface_drift_mean``, ``surface_drift_p99``, the same for `DRIFT_SAMPLES`
      area-weighted points of the surface, which also sees a face that spans off the input
      between good vertices. All over the reference's bounding-box diagonal. One-sided:
      they say whether the output left its input, not whether it covers it.
    """
    order, start, count = edge_groups(mesh)
    n_edges = len(count)
    fi = mesh.face_index
    two = start[count == 2]
    lab = corner_fans(mesh, chained_pairs(order, start, count)) if fi.size else fi
    fans_per_vertex = np.bincount(fi[np.unique(lab, return_index=True)[1]], minlength=1)
    report: dict[str, Any] = {
        "num_vertices": mesh.num_vertices,
        "num_faces": mesh.num_faces,
        "components": _components(mesh, order, start, count),
        "boundary_edge_share": float((count == 1).mean()) if n_edges else None,
        "non_manifold_edges": int((count > 2).sum()),
        "non_manifold_vertices": int((fans_per_vertex > 1).sum()),
        "misoriented_edges": int((fi[order[two]] == fi[order[two + 1]]).sum()),
        "self_intersecting_faces": welded_self_intersections(mesh),
        "small_angle_share": small_angle_share(mesh),
        "quad_share": float((mesh.face_size == 4).mean()) if mesh.num_faces else None,
    }
    if reference is not None:
        report.update(drift(mesh, np.asarray(reference, np.float64).reshape(-1, 3)))
    return report


def edge_components(mesh: PolyMesh) -> int:
    """The report's ``components``: polygons joined through shared edges (a bow-tie vertex
    joins nothing: the writer splits it)."""
    return _components(mesh, *edge_groups(mesh))


def _components(mesh: PolyMesh, order: np.ndarray, start: np.ndarray, count: np.ndarray) -> int:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if not mesh.num_faces:
        return 0
    face = np.repeat(np.arange(mesh.num_faces), mesh.face_size)
    p = face[chained_pairs(order, start, count)].reshape(-1, 2)
    n = mesh.num_faces
    g = coo_matrix((np.ones(len(p)), (p[:, 0], p[:, 1])), shape=(n, n))
    return int(connected_components(g, directed=False)[0])


def welded_self_intersections(mesh: PolyMesh) -> int:
    """`self_intersecting_faces` of the mesh with coincident vertices welded: pymeshlab skips
    triangles that share a vertex, and the copies `make_edge_manifold` makes at a bow-tie
    would otherwise make its two fans "intersect" where they only touch."""
    return self_intersecting_faces(mesh.welded())


def small_angle_share(mesh: PolyMesh, degrees: float = SMALL_ANGLE_DEG) -> float | None:
    """Share of fan triangles whose smallest corner angle is under ``degrees``."""
    tris, _ = mesh.triangulate()
    if not len(tris):
        return None
    p = mesh.vertices[tris]  # [T,3,3]
    cos_max = np.full(len(tris), -1.0)  # the smallest angle has the largest cosine
    for k in range(3):
        a, b = p[:, (k + 1) % 3] - p[:, k], p[:, (k + 2) % 3] - p[:, k]
        nab = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
        c = np.einsum("ij,ij->i", a, b) / np.where(nab > 0, nab, 1.0)
        cos_max = np.maximum(cos_max, np.where(nab > 0, c, 1.0))  # a zero side: angle 0
    angle = np.degrees(np.arccos(np.clip(cos_max, -1.0, 1.0)))
    return float((angle < degrees).mean())


def drift(mesh: PolyMesh, reference: np.ndarray) -> dict[str, float | None]:
    """``drift_*`` and ``surface_drift_*`` of `quality_report`."""
    from scipy.spatial import cKDTree

    keys = ("drift_mean", "drift_p99", "surface_drift_mean", "surface_drift_p99")
    if not len(reference) or not mesh.num_faces:
        return dict.fromkeys(keys, None)
    diag = float(np.linalg.norm(reference.max(0) - reference.min(0))) or 1.0
    tree = cKDTree(reference)
    used = np.unique(mesh.face_index)
    d_v = tree.query(mesh.vertices[used])[0] / diag
    d_s = tree.query(surface_samples(mesh))[0] / diag
    return {
        "drift_mean": float(d_v.mean()),
        "drift_p99": float(np.percentile(d_v, 99)),
        "surface_drift_mean": float(d_s.mean()),
        "surface_drift_p99": float(np.percentile(d_s, 99)),
    }


def surface_samples(mesh: PolyMesh, n: int = DRIFT_SAMPLES) -> np.ndarray:
    """``[n,3]`` area-weighted points on the fan triangles, from a stream fixed by the mesh's
    size (same mesh, same points); the vertices alone where the surface has no area."""
    tris, _ = mesh.triangulate()
    p = mesh.vertices[tris]
    area = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    if not area.sum() > 0:
        return mesh.vertices[np.unique(mesh.face_index)]
    rng = rng_for(0, "quality_report", mesh.num_vertices, mesh.num_faces)
    t = rng.choice(len(tris), size=n, p=area / area.sum())
    u, w = rng.random(n), rng.random(n)
    flip = u + w > 1
    u, w = np.where(flip, 1 - u, u), np.where(flip, 1 - w, w)
    q = p[t]
    return q[:, 0] + u[:, None] * (q[:, 1] - q[:, 0]) + w[:, None] * (q[:, 2] - q[:, 0])
