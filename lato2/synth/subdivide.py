"""Subdivision: raise vertex density while keeping (or creating) quad-dominant connectivity.

``quad_split`` turns every n-gon into n quads (face centre + edge midpoints), optionally with
Catmull-Clark smoothing; ``midpoint_split`` turns every triangle into four (loop-style
topology, linear positions). Vertex counts are predictable, so callers can respect a budget.
"""

from __future__ import annotations

import numpy as np

from lato2.mesh.polymesh import PolyMesh
from lato2.synth.checks import edge_index


def quad_split_count(mesh: PolyMesh) -> int:
    """Vertices after ``quad_split``: V + E + F."""
    return mesh.num_vertices + len(mesh.edges()) + mesh.num_faces


def quad_split(mesh: PolyMesh, smooth: bool = False) -> PolyMesh:
    """Split each n-gon into n quads; ``smooth`` applies Catmull-Clark vertex rules.

    Boundary edges (used by one polygon) get plain midpoints and boundary vertices stay put,
    so open meshes do not shrink away from their rims.
    """
    v, fs = mesh.vertices, mesh.face_size
    nv, nf = mesh.num_vertices, mesh.num_faces
    edges, he_edge = edge_index(mesh)
    he = mesh.half_edges()
    he_face = np.repeat(np.arange(nf), fs)
    face_pts = np.zeros((nf, 3))
    np.add.at(face_pts, he_face, v[he[:, 0]])
    face_pts /= fs[:, None]
    mid = 0.5 * (v[edges[:, 0]] + v[edges[:, 1]])
    edge_pts = mid
    new_v = v
    if smooth:
        n_adj = np.bincount(he_edge, minlength=len(edges))
        face_sum = np.zeros((len(edges), 3))
        np.add.at(face_sum, he_edge, face_pts[he_face])
        inner = n_adj == 2
        edge_pts = mid.copy()
        edge_pts[inner] = 0.5 * mid[inner] + 0.25 * face_sum[inner]
        # Vertex rule (Q + 2R + (k-3)P)/k for vertices with no boundary edge.
        k = np.bincount(edges.reshape(-1), minlength=nv).astype(np.float64)
        r = np.zeros((nv, 3))
        np.add.at(r, edges[:, 0], mid)
        np.add.at(r, edges[:, 1], mid)
        q = np.zeros((nv, 3))
        np.add.at(q, he[:, 0], face_pts[he_face])
        nfaces = np.bincount(he[:, 0], minlength=nv).astype(np.float64)
        on_rim = np.zeros(nv, bool)
        on_rim[edges[~inner].reshape(-1)] = True
        ok = ~on_rim & (k > 0)
        new_v = v.copy()
        new_v[ok] = (
            q[ok] / nfaces[ok, None] + 2.0 * r[ok] / k[ok, None] + (k[ok, None] - 3.0) * v[ok]
        ) / k[ok, None]
    out_v = np.concatenate([new_v, edge_pts, face_pts])
    # Quad per polygon corner: corner, midpoint of its outgoing edge, centre, incoming midpoint.
    off = mesh.face_offsets
    prev = np.arange(he.shape[0]) - 1
    prev[off[:-1]] = off[1:] - 1
    e_out = nv + he_edge
    e_in = nv + he_edge[prev]
    centre = nv + len(edges) + he_face
    quads = np.stack([he[:, 0], e_out, centre, e_in], -1)
    return PolyMesh.from_polygons(out_v, quads)


def midpoint_split_count(mesh: PolyMesh) -> int:
    """Vertices after ``midpoint_split``: V + E."""
    return mesh.num_vertices + len(mesh.edges())


def midpoint_split(mesh: PolyMesh) -> PolyMesh:
    """Split each triangle into four through its edge midpoints (triangle meshes only)."""
    if mesh.num_faces and not np.all(mesh.face_size == 3):
        raise ValueError("midpoint_split needs a triangle mesh; use quad_split for polygons")
    v, nv = mesh.vertices, mesh.num_vertices
    edges, he_edge = edge_index(mesh)
    out_v = np.concatenate([v, 0.5 * (v[edges[:, 0]] + v[edges[:, 1]])])
    t = mesh.face_index.reshape(-1, 3)
    m = nv + he_edge.reshape(-1, 3)  # m[:,k] is the midpoint of edge (t[:,k], t[:,k+1])
    tris = np.concatenate(
        [
            np.stack([t[:, 0], m[:, 0], m[:, 2]], -1),
            np.stack([t[:, 1], m[:, 1], m[:, 0]], -1),
            np.stack([t[:, 2], m[:, 2], m[:, 1]], -1),
            m,
        ]
    )
    return PolyMesh.from_triangles(out_v, tris)


def triangulate(mesh: PolyMesh) -> PolyMesh:
    """Fan-triangulate every polygon (the shared convention, ``PolyMesh.triangulate``)."""
    tris, _ = mesh.triangulate()
    return PolyMesh.from_triangles(mesh.vertices, tris)
