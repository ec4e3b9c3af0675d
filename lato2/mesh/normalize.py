"""Bounding-box normalisation into [-0.5, 0.5]^3, as in the LATO.2 release (up to its shift).

Every grid in the project assumes this cube, so a mesh must pass through here before
sampling or voxelisation.
"""

from __future__ import annotations

import numpy as np

from lato2.mesh.errors import DegenerateMeshError
from lato2.mesh.polymesh import PolyMesh

__all__ = ["DegenerateMeshError", "bbox_transform", "normalize", "normalize_points"]


def bbox_transform(vertices: np.ndarray, name: str = "mesh") -> tuple[np.ndarray, float]:
    """(centre, scale) such that ``(v - centre) / scale`` lies in [-0.5, 0.5]^3.

    The largest extent becomes exactly 1, so the longest axis spans the whole cube.
    """
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    if not len(v):
        raise DegenerateMeshError(f"{name} has no vertices to normalise")
    if not np.isfinite(v).all():
        raise DegenerateMeshError(f"{name} has non-finite vertex coordinates")
    lo, hi = v.min(axis=0), v.max(axis=0)
    scale = float((hi - lo).max())
    if not scale > 0:
        raise DegenerateMeshError(f"{name} has a zero-size bounding box; cannot normalise")
    return (lo + hi) / 2.0, scale


def normalize_points(vertices: np.ndarray, name: str = "mesh") -> np.ndarray:
    """float64 [V,3] mapped by their own bounding box into [-0.5, 0.5]^3."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    centre, scale = bbox_transform(v, name)
    # Rounding can push an extreme coordinate a hair past 0.5; the cube is a hard contract.
    return np.clip((v - centre) / scale, -0.5, 0.5)


def normalize(mesh: PolyMesh) -> PolyMesh:
    """Centre the bounding box at the origin and divide by its largest extent."""
    return mesh.with_vertices(normalize_points(mesh.vertices))
