"""Which vertices and faces an edit regenerates: the junction (stitching) and the transition
region (part transformation).

Stitching rule: a vertex of one input is a junction vertex when a vertex of another input
lies within ``radius_scale`` x the union's median edge length of it; the region then grows
by ``rings`` edge rings inside its own input, so the regenerated band is wide enough for
faces to bridge the gap. The faces of each input that touch a junction vertex are dropped
(unless ``--keep-internal``) and the junction is re-connected by the T-Flow.

Transformation rule (the issue's): the transition faces are those that join a moved and an
unmoved vertex; their corners are the junction vertices. Every other face is kept verbatim.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from lato2.mesh.polymesh import PolyMesh


def median_edge_length(vertices: np.ndarray, edges: np.ndarray) -> float:
    """The median polygon edge length (0 for no edges): the mesh's own unit of distance."""
    if not len(edges):
        return 0.0
    return float(np.median(np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)))


def grow_rings(mask: np.ndarray, edges: np.ndarray, rings: int) -> np.ndarray:
    """``mask`` grown by ``rings`` steps along ``edges [E,2]``."""
    out = np.asarray(mask, bool).copy()
    for _ in range(rings):
        hit = out[edges[:, 0]] | out[edges[:, 1]]
        out[edges[hit].reshape(-1)] = True
    return out


def stitch_junction(
    vertices: np.ndarray,
    part: np.ndarray,
    edges: np.ndarray,
    radius_scale: float = 2.0,
    rings: int = 1,
) -> np.ndarray:
    """``[V]`` bool junction of a union of parts (``part [V]`` the input of each vertex,
    ``edges`` the union of the inputs' own edges); see the module docstring."""
    v, part = np.asarray(vertices, np.float64), np.asarray(part)
    radius = radius_scale * median_edge_length(v, edges)
    seed = np.zeros(len(v), bool)
    for p in np.unique(part):
        mine, other = part == p, part != p
        if not other.any():
            continue
        dist, _ = cKDTree(v[other]).query(v[mine], k=1)
        seed[np.flatnonzero(mine)[dist <= radius]] = True
    return grow_rings(seed, edges, rings)


def face_vertex_any(mesh: PolyMesh, mask: np.ndarray) -> np.ndarray:
    """``[F]`` bool: the polygon has a corner in the vertex ``mask``."""
    hit = np.asarray(mask, bool)[mesh.face_index].astype(np.int64)
    return np.add.reduceat(hit, mesh.face_offsets[:-1]) > 0 if mesh.num_faces else hit[:0] > 0


def transition_faces(mesh: PolyMesh, moved: np.ndarray) -> np.ndarray:
    """``[F]`` bool: the faces with both a moved and an unmoved corner."""
    return face_vertex_any(mesh, moved) & face_vertex_any(mesh, ~np.asarray(moved, bool))


def face_corners(mesh: PolyMesh, faces: np.ndarray) -> np.ndarray:
    """``[V]`` bool: the corners of the polygons in the face mask ``faces``."""
    out = np.zeros(mesh.num_vertices, bool)
    out[mesh.face_index[np.repeat(np.asarray(faces, bool), mesh.face_size)]] = True
    return out


def polygons_of(mesh: PolyMesh, faces: np.ndarray) -> list[np.ndarray]:
    """The polygons in the face mask ``faces``, in order."""
    return [p for p, keep in zip(mesh.polygons(), np.asarray(faces, bool), strict=True) if keep]


def concat(meshes: Sequence[PolyMesh]) -> tuple[PolyMesh, np.ndarray]:
    """One mesh of disjoint copies, and ``part [V]``: which input each vertex came from."""
    offs = np.cumsum([0, *[m.num_vertices for m in meshes]])
    v = np.concatenate([m.vertices for m in meshes])
    fi = np.concatenate([m.face_index + o for m, o in zip(meshes, offs[:-1], strict=True)])
    fs = np.concatenate([m.face_size for m in meshes])
    part = np.repeat(np.arange(len(meshes)), [m.num_vertices for m in meshes])
    return PolyMesh(v, fi, fs), part
