"""The classical anchor a user would pick instead: Screened Poisson from the same condition
points and normals (pymeshlab, octree depth ``generate.poisson_depth``, one thread), then quadric edge-collapse decimation to
the requested vertex count. Decimation targets faces, so it runs from the Poisson mesh with
``2 N`` faces (a closed triangle mesh has F ~ 2V), then once more with the target corrected
by the count it got; the result is a dense, even triangle mesh at about N vertices.
"""

from __future__ import annotations

import numpy as np

from lato2.mesh.polymesh import PolyMesh

POISSON_DEPTH = 8


def poisson_mesh(
    points: np.ndarray, normals: np.ndarray, num_vertices: int, depth: int = POISSON_DEPTH
) -> PolyMesh:
    """Screened Poisson + quadric decimation to about ``num_vertices`` vertices."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(
        pymeshlab.Mesh(
            vertex_matrix=np.asarray(points, np.float64),
            v_normals_matrix=np.asarray(normals, np.float64),
        )
    )
    ms.generate_surface_reconstruction_screened_poisson(depth=depth, threads=1)
    dense = ms.current_mesh_id()
    target = max(4, 2 * int(num_vertices))
    for _ in range(2):
        ms.set_current_mesh(dense)
        ms.add_mesh(ms.current_mesh())  # a copy, so each try decimates the Poisson mesh
        if ms.current_mesh().vertex_number() > num_vertices:
            ms.meshing_decimation_quadric_edge_collapse(
                targetfacenum=target, preservenormal=True, autoclean=True
            )
        got = ms.current_mesh().vertex_number()
        target = max(4, round(target * num_vertices / max(got, 1)))
    m = ms.current_mesh()
    tris = np.asarray(m.face_matrix(), np.int64).reshape(-1, 3)
    return PolyMesh.from_polygons(np.asarray(m.vertex_matrix(), np.float64), tris.tolist())
