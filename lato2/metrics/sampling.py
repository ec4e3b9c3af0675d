"""Area-weighted surface samples with normals, and the optional unit-box normalisation.

Surface metrics compare meshes through point samples, so the sampler decides what the metric
means: every unit of area is equally likely, whatever the tessellation.
"""

from __future__ import annotations

import numpy as np

from lato2.mesh.normalize import normalize_points
from lato2.mesh.polymesh import PolyMesh
from lato2.metrics.distance import as_points

MeshLike = PolyMesh | tuple[np.ndarray, np.ndarray]


def as_triangles(mesh: MeshLike, name: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """(vertices float64 [V,3], triangles int64 [T,3]) from a PolyMesh (fan-triangulated) or a
    (vertices, triangles) pair, validated."""
    if isinstance(mesh, PolyMesh):
        return as_points(mesh.vertices, f"{name} vertices"), mesh.triangulate()[0]
    try:
        vertices, triangles = mesh
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a PolyMesh or (vertices, triangles)") from None
    v = as_points(vertices, f"{name} vertices")
    t = np.asarray(triangles)
    if t.size == 0:
        return v, np.zeros((0, 3), np.int64)
    if t.ndim != 2 or t.shape[1] != 3 or not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"{name} triangles must be an int [T,3] array, got {t.dtype} {t.shape}")
    if t.min() < 0 or t.max() >= len(v):
        raise ValueError(f"{name} triangle index out of range [0, {len(v)})")
    return v, t.astype(np.int64, copy=False)


def normalize_unit_box(vertices: np.ndarray, name: str = "mesh") -> np.ndarray:
    """The project's one bbox normalisation (``lato2.mesh.normalize``), after the metrics'
    own [N,3]/finite check, so a bad argument is named; degenerate input raises
    ``DegenerateMeshError`` (a ValueError)."""
    return normalize_points(as_points(vertices, name), name)


def triangle_frames(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per triangle: area [T] and unit normal [T,3] (zero for a degenerate triangle)."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    cross = np.cross(b - a, c - a)
    norm = np.linalg.norm(cross, axis=1)
    normals = np.divide(cross, norm[:, None], out=np.zeros_like(cross), where=norm[:, None] > 0)
    return 0.5 * norm, normals


def sample_surface(
    vertices: np.ndarray,
    triangles: np.ndarray,
    num_points: int,
    rng: np.random.Generator,
    name: str = "mesh",
) -> tuple[np.ndarray, np.ndarray]:
    """Points [N,3] and unit face normals [N,3], uniform over the surface area.

    One U(0,1)^3 row per point: column 0 picks a triangle by inverse-CDF of area (zero-area
    triangles are never picked), columns 1-2 a uniform point inside it (the unit square folded
    onto the triangle).
    """
    if not len(triangles):
        raise ValueError(f"{name} has no faces")
    area, normals = triangle_frames(vertices, triangles)
    cdf = np.cumsum(area)
    total = float(cdf[-1])
    if not total > 0.0:
        raise ValueError(f"{name} has zero surface area")
    uniforms = rng.random((num_points, 3))
    tri = np.searchsorted(cdf, uniforms[:, 0] * total, side="right")
    tri = np.minimum(tri, len(triangles) - 1)
    u, w = uniforms[:, 1], uniforms[:, 2]
    fold = u + w > 1.0
    u[fold], w[fold] = 1.0 - u[fold], 1.0 - w[fold]
    a, b, c = (vertices[triangles[tri, k]] for k in range(3))
    points = a + u[:, None] * (b - a) + w[:, None] * (c - a)
    return points, normals[tri]
