"""Rigid placement and composition of parts (normalisation is ``lato2.mesh.normalize``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lato2.mesh.polymesh import PolyMesh


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniform random proper rotation [3,3] (det +1, so polygon winding stays outward)."""
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def place(
    mesh: PolyMesh, rotation: np.ndarray, scale: np.ndarray | float, offset: np.ndarray
) -> PolyMesh:
    """Scale (per axis, all > 0), then rotate, then translate."""
    scale = np.broadcast_to(np.asarray(scale, np.float64), (3,))
    if np.any(scale <= 0):
        raise ValueError("scale must be positive (a mirror would flip the winding)")
    return mesh.with_vertices((mesh.vertices * scale) @ np.asarray(rotation).T + offset)


def concatenate(parts: Sequence[PolyMesh]) -> PolyMesh:
    """Disjoint union: each part becomes its own connected component (no booleans)."""
    if not parts:
        raise ValueError("concatenate needs at least one part")
    shift = np.cumsum([0] + [p.num_vertices for p in parts[:-1]])
    return PolyMesh(
        np.concatenate([p.vertices for p in parts]),
        np.concatenate([p.face_index + s for p, s in zip(parts, shift, strict=True)]),
        np.concatenate([p.face_size for p in parts]),
    )
