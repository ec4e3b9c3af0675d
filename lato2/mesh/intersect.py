"""Which polygons cut another: pymeshlab's self-intersection test, per polygon.

The hole closing accepts a fill, a fan or a flip only when it cuts nothing
(`lato2.topology.fill`, `fans`, `flips`, `repair`), editing reports the count, and every
written mesh's quality report holds it (`lato2.mesh.quality`, on the mesh with coincident
vertices welded first); so the one test lives here, below all of them. Polygons count once,
whichever of their fan triangles is hit.
"""

from __future__ import annotations

import numpy as np

from lato2.mesh.polymesh import PolyMesh


def self_intersecting_faces(mesh: PolyMesh) -> int:
    """Polygons with a fan triangle that pymeshlab's
    ``compute_selection_by_self_intersections_per_face`` selects."""
    return int(self_intersecting_mask(mesh).sum())


def self_intersecting_mask(mesh: PolyMesh) -> np.ndarray:
    """``[F]`` bool, per polygon in order: the polygons `self_intersecting_faces` counts."""
    import pymeshlab

    tris, poly = mesh.triangulate()
    out = np.zeros(mesh.num_faces, bool)
    if not len(tris):
        return out
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=mesh.vertices, face_matrix=tris.astype(np.int32)))
    ms.compute_selection_by_self_intersections_per_face()
    hit = np.asarray(ms.current_mesh().face_selection_array(), bool)
    out[poly[hit]] = True
    return out
