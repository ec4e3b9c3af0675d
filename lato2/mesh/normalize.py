"""Bounding-box normalisation into [-0.5, 0.5]^3, as in the LATO.2 release (up to its shift).

Every grid in the project assumes this cube, so a mesh must pass through here before
sampling or voxelisation.
"""

from __future__ import annotations

import numpy as np

from lato2.mesh.polymesh import PolyMesh


class DegenerateMeshError(ValueError):
    """A mesh whose bounding box has zero extent (a point) cannot be scaled to the cube."""


def bbox_transform(vertices: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre, scale) such that ``(v - centre) / scale`` lies in [-0.5, 0.5]^3.

    The largest extent becomes exactly 1, so the longest axis spans the whole cube.
    """
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    if not len(v):
        raise DegenerateMeshError("no vertices to normalise")
    if not np.isfinite(v).all():
        raise DegenerateMeshError("non-finite vertex coordinates")
    lo, hi = v.min(axis=0), v.max(axis=0)
    scale = float((hi - lo).max())
    if not scale > 0:
        raise DegenerateMeshError("bounding box has zero extent")
    return (lo + hi) / 2.0, scale


def normalize(mesh: PolyMesh) -> PolyMesh:
    """Centre the bounding box at the origin and divide by its largest extent."""
    centre, scale = bbox_transform(mesh.vertices)
    v = (mesh.vertices - centre) / scale
    # Rounding can push an extreme coordinate a hair past 0.5; the cube is a hard contract.
    return mesh.with_vertices(np.clip(v, -0.5, 0.5))
