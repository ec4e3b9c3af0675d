"""Vertex clustering on the fine grid: merge at the mean, then drop collapsed/duplicate faces."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lato2.data.cells import cell_keys
from lato2.data.cluster import cluster_vertices
from lato2.grid import from_offset, voxelize
from lato2.mesh.normalize import normalize
from lato2.mesh.obj import load_obj
from lato2.mesh.polymesh import PolyMesh
from tests.badmeshes import CUBE_QUADS, CUBE_VERTS

RES = 16  # voxel size 1/16
RAW = Path(__file__).resolve().parents[1] / "data" / "raw"  # committed meshes


def _square_with_close_vertex() -> PolyMesh:
    """A quad plus a vertex a hair from corner 1 (same voxel) used by a sliver triangle."""
    v = np.array(
        [[-0.4, -0.4, 0.0], [0.4, -0.4, 0.0], [0.4, 0.4, 0.0], [-0.4, 0.4, 0.0], [0.41, -0.39, 0.0]]
    )
    return PolyMesh.from_polygons(v, [[0, 1, 2, 3], [1, 4, 2]])


def test_two_vertices_in_one_voxel_merge_at_their_mean() -> None:
    mesh = _square_with_close_vertex()
    cm = cluster_vertices(mesh, RES)
    assert cm.num_collisions == 1
    assert cm.mesh.num_vertices == 4
    merged = (mesh.vertices[1] + mesh.vertices[4]) / 2
    assert np.isclose(cm.mesh.vertices, merged).all(axis=1).sum() == 1
    # The sliver triangle collapsed to two distinct corners and was dropped.
    assert cm.num_dropped_faces == 1
    assert cm.mesh.face_size.tolist() == [4]
    assert len(cm.mesh.edges()) == 4


def test_quad_with_merged_corners_becomes_a_triangle() -> None:
    v = np.array([[-0.4, -0.4, 0.0], [0.4, -0.4, 0.0], [0.401, -0.401, 0.0], [0.0, 0.4, 0.0]])
    cm = cluster_vertices(PolyMesh.from_polygons(v, [[0, 1, 2, 3]]), RES)
    assert cm.mesh.face_size.tolist() == [3]
    assert cm.num_dropped_faces == 0
    assert cm.num_collisions == 1


def test_duplicate_polygons_keep_the_first_and_unreferenced_vertices_go() -> None:
    v = (CUBE_VERTS - 0.5) * 0.8
    v = np.concatenate([v, [[0.0, 0.0, 0.0]]])  # an unreferenced vertex
    reversed_start = CUBE_QUADS[0][::-1][1:] + CUBE_QUADS[0][::-1][:1]
    cm = cluster_vertices(PolyMesh.from_polygons(v, [*CUBE_QUADS, reversed_start]), RES)
    assert cm.mesh.num_faces == 6
    assert cm.num_dropped_faces == 1
    assert cm.mesh.num_vertices == 8
    assert cm.num_collisions == 0
    # Surviving polygons keep their input order: the first one is still the first quad.
    first = cm.mesh.vertices[cm.mesh.polygons()[0]]
    assert np.allclose(first, v[CUBE_QUADS[0]])


def test_polygon_with_repeated_corner_collapsing_to_two_is_dropped() -> None:
    v = np.array([[-0.4, 0, 0], [0.4, 0, 0], [0.0, 0.4, 0], [0.401, 0.001, 0]])
    cm = cluster_vertices(PolyMesh.from_polygons(v, [[0, 1, 2], [0, 1, 0, 3]]), RES)
    assert cm.mesh.num_faces == 1
    assert cm.num_dropped_faces == 1


def test_coords_offsets_and_order_describe_the_clustered_vertices() -> None:
    mesh = normalize(load_obj(RAW / "oded_spot_control_mesh.obj"))
    cm = cluster_vertices(mesh, RES)
    assert cm.num_collisions > 0  # coarse grid: some vertices must merge
    coords, offsets = cm.fine_coords, cm.fine_offsets
    assert coords.dtype == np.int32 and offsets.dtype == np.float32
    assert (voxelize(cm.mesh.vertices, RES) == coords).all()
    keys = cell_keys(coords, RES)
    assert (np.diff(keys) > 0).all()  # unique voxels, sorted by (x, y, z)
    assert np.abs(offsets).max() <= 1.0
    assert np.allclose(from_offset(coords, offsets, RES), cm.mesh.vertices, atol=1e-6)
    assert cm.mesh.num_vertices == mesh.num_vertices - cm.num_collisions
    # Every remaining polygon has >= 3 distinct corners; every vertex is used.
    assert all(len(set(p.tolist())) >= 3 for p in cm.mesh.polygons())
    assert np.unique(cm.mesh.face_index).size == cm.mesh.num_vertices


def test_empty_mesh_is_an_error() -> None:
    with pytest.raises(ValueError, match="no vertices"):
        cluster_vertices(PolyMesh.from_polygons(np.zeros((0, 3)), []), RES)


def test_polygon_folded_onto_itself_is_split_into_simple_loops() -> None:
    """Clustering can turn a hexagon into ``a b c d b e``: keep its simple loops only."""
    from lato2.data.cluster import _simple_loops

    assert _simple_loops([0, 1, 2, 3, 1, 4]) == [[1, 2, 3], [0, 1, 4]]
    assert _simple_loops([0, 1, 2, 1]) == []  # a b c b: no face left
    assert _simple_loops([0, 1, 2, 3]) == [[0, 1, 2, 3]]


def test_cluster_never_outputs_a_polygon_with_a_repeated_corner() -> None:
    from lato2.data.cluster import cluster_vertices
    from lato2.mesh.polymesh import PolyMesh

    # a hexagon whose vertices 1 and 4 fall into one fine voxel -> a b c d b e
    ang = np.linspace(0, 2 * np.pi, 7)[:-1]
    v = np.stack([0.4 * np.cos(ang), 0.4 * np.sin(ang), np.zeros(6)], axis=1)
    v[4] = v[1] + 1e-4
    out = cluster_vertices(PolyMesh.from_polygons(v, [[0, 1, 2, 3, 4, 5]]), 64).mesh
    for poly in out.polygons():
        assert len(set(poly.tolist())) == len(poly)
    assert sorted(len(p) for p in out.polygons()) == [3, 3]
