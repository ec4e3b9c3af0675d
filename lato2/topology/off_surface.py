"""Faces that leave a point cloud's surface: a face spanning a gap of the cloud (the hole of
a torus, the space between two fins) has points of its own far from every cloud point, while
a face on the surface stays within about one point spacing of it everywhere."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from lato2.mesh.polymesh import PolyMesh

# where each fan triangle is probed: its centroid, near each corner, and each side's middle
PROBES = np.array(
    [[1 / 3, 1 / 3, 1 / 3], [0.6, 0.2, 0.2], [0.2, 0.6, 0.2], [0.2, 0.2, 0.6],
     [0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.5, 0.0, 0.5]]
)  # fmt: skip


class PointSupport:
    """The surface a cloud ``points [P,3]`` samples, with each point's local spacing: the
    distance to its ``k``-th nearest neighbour (a sparse patch of the cloud gets a wider
    tolerance than a dense one)."""

    def __init__(self, points: np.ndarray, k: int = 8) -> None:
        self.points = np.asarray(points, np.float64).reshape(-1, 3)
        self.tree = cKDTree(self.points)
        kk = min(k + 1, len(self.points))
        d = self.tree.query(self.points, k=kk)[0] if kk > 1 else np.zeros((len(self.points), 1))
        self.spacing = np.asarray(d).reshape(len(self.points), -1)[:, -1]

    def off(self, vertices: np.ndarray, polygons: list[np.ndarray], factor: float) -> np.ndarray:
        """``[F]`` bool: the polygons with a probe farther than ``factor`` x the spacing of
        its nearest cloud point from that point."""
        if not polygons:
            return np.zeros(0, bool)
        mesh = PolyMesh.from_polygons(np.asarray(vertices, np.float64), polygons)
        tris, src = mesh.triangulate()
        probes = np.einsum("bk,tkj->tbj", PROBES, mesh.vertices[tris]).reshape(-1, 3)
        d, i = self.tree.query(probes)
        far = (d > factor * self.spacing[i]).reshape(len(tris), len(PROBES)).any(1)
        return np.bincount(src[far], minlength=len(polygons)) > 0

    def keep(self, vertices: np.ndarray, polygons: list[np.ndarray], factor: float) -> list:
        """The polygons that stay on the surface (all of them with ``factor`` 0)."""
        if factor <= 0 or not polygons:
            return list(polygons)
        off = self.off(vertices, polygons, factor)
        return [q for q, o in zip(polygons, off, strict=True) if not o]
