"""What the issue reports of an edit: stretched faces, seam boundary edges and components
(the self-intersecting faces: `lato2.mesh.intersect`, which the closing uses too)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lato2.mesh.polymesh import PolyMesh

STRETCH = 3.0  # a face is stretched when its longest edge exceeds this x the median edge


def face_max_edge(mesh: PolyMesh) -> np.ndarray:
    """``[F]`` the longest edge of each polygon."""
    he = mesh.half_edges()
    length = np.linalg.norm(mesh.vertices[he[:, 0]] - mesh.vertices[he[:, 1]], axis=1)
    return np.maximum.reduceat(length, mesh.face_offsets[:-1]) if mesh.num_faces else length


def stretched_faces(mesh: PolyMesh, unit: float, factor: float = STRETCH) -> int:
    """Polygons whose longest edge is above ``factor`` x ``unit`` (the input's median edge)."""
    return int((face_max_edge(mesh) > factor * unit).sum())


def boundary_edges(mesh: PolyMesh) -> np.ndarray:
    """``[B,2]`` the edges of exactly one polygon."""
    e, counts = np.unique(np.sort(mesh.half_edges(), axis=1), axis=0, return_counts=True)
    return e[counts == 1]


def vertex_components(mesh: PolyMesh) -> np.ndarray:
    """``[V]`` the connected component of each vertex over the polygons' edges (a vertex on
    no face is a component of its own)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e, n = mesh.edges(), mesh.num_vertices
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return connected_components(g, directed=False)[1]


def face_components(n: int, faces: Sequence[np.ndarray]) -> np.ndarray:
    """``[len(faces)]`` the connected component of each polygon (over ``n`` vertices) where
    polygons that share a vertex are connected; labels in order of each component's first
    polygon."""
    if not len(faces):
        return np.zeros(0, np.int64)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rows = np.concatenate([np.full(len(p), k) for k, p in enumerate(faces)])
    cols = np.concatenate(faces) + len(faces)  # face -> vertex incidence, one graph
    size = len(faces) + n
    g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(size, size))
    return connected_components(g, directed=False)[1][: len(faces)]  # face nodes come first


def components_touching(mesh: PolyMesh, vertices: np.ndarray) -> int:
    """How many connected components of the face graph hold a vertex of the mask."""
    label = vertex_components(mesh)
    used = np.zeros(mesh.num_vertices, bool)
    used[mesh.face_index] = True
    return int(np.unique(label[np.asarray(vertices, bool) & used]).size)
