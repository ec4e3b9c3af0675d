"""pymeshlab cleanup keeps authored polygons; each step does what its param says."""

from __future__ import annotations

import numpy as np
import pytest

from lato2.config.ingest import IngestConfig
from lato2.data import vdf
from lato2.mesh.clean import clean_mesh, regroup
from lato2.mesh.normalize import DegenerateMeshError, normalize
from lato2.mesh.polymesh import PolyMesh
from lato2.metrics.sampling import normalize_unit_box
from tests.badmeshes import CUBE_QUADS, CUBE_VERTS

CFG = IngestConfig()


def _cube() -> PolyMesh:
    return PolyMesh.from_polygons(CUBE_VERTS, CUBE_QUADS)


def _edge_counts(m: PolyMesh) -> np.ndarray:
    return np.unique(np.sort(m.half_edges(), axis=1), axis=0, return_counts=True)[1]


def test_quad_cube_keeps_quads_and_edges() -> None:
    cube = _cube()
    out = clean_mesh(cube, CFG)
    assert out.mesh.num_vertices == 8
    assert out.mesh.face_size.tolist() == [4] * 6
    assert len(out.mesh.edges()) == 12  # 18 would mean the diagonals leaked in
    np.testing.assert_array_equal(out.mesh.edges(), cube.edges())
    assert out.split_polygons == 0


def test_split_cube_is_welded_back_to_eight_vertices() -> None:
    # One copy of the corners per face, as glTF stores them (plus a 1e-9 jitter).
    rng = np.random.default_rng(0)
    verts = np.concatenate([CUBE_VERTS[q] for q in CUBE_QUADS])
    verts = verts + rng.uniform(-1e-9, 1e-9, verts.shape)
    quads = np.arange(24).reshape(6, 4).tolist()
    out = clean_mesh(PolyMesh.from_polygons(verts, quads), CFG).mesh
    assert out.num_vertices == 8 and out.face_size.tolist() == [4] * 6
    assert len(out.edges()) == 12 and out.is_watertight()


def test_merge_threshold_is_relative_and_switchable() -> None:
    near = CUBE_VERTS.copy()
    near = np.concatenate([near, near[:1] + [1e-4, 0, 0]])  # vertex 8 is 1e-4 from vertex 0
    quads = [list(q) for q in CUBE_QUADS]
    quads[0] = [8, 1, 3, 2]  # one face uses the near-copy
    mesh = PolyMesh.from_polygons(near, quads)
    merged = clean_mesh(mesh, IngestConfig(merge_threshold=1e-3)).mesh
    kept = clean_mesh(mesh, IngestConfig(merge_threshold=1e-6)).mesh
    assert merged.num_vertices == 8 and merged.is_watertight()
    assert kept.num_vertices == 9 and not kept.is_watertight()
    big = mesh.with_vertices(mesh.vertices * 1000.0)  # same relative gap, 1000x larger mesh
    assert clean_mesh(big, IngestConfig(merge_threshold=1e-3)).mesh.num_vertices == 8


def test_duplicate_polygons_removed_in_either_winding() -> None:
    quads = CUBE_QUADS + [CUBE_QUADS[0], CUBE_QUADS[1][::-1], CUBE_QUADS[2][1:] + CUBE_QUADS[2][:1]]
    out = clean_mesh(PolyMesh.from_polygons(CUBE_VERTS, quads), CFG).mesh
    assert out.face_size.tolist() == [4] * 6 and len(out.edges()) == 12
    off = IngestConfig(remove_duplicates=False, repair_non_manifold=False)
    assert clean_mesh(PolyMesh.from_polygons(CUBE_VERTS, quads), off).mesh.num_faces == 9


def test_unreferenced_vertices_removed_and_faces_remapped() -> None:
    verts = np.concatenate([[[5.0, 5, 5], [6.0, 6, 6]], CUBE_VERTS])  # two strays first
    quads = (np.array(CUBE_QUADS) + 2).tolist()
    out = clean_mesh(PolyMesh.from_polygons(verts, quads), CFG).mesh
    assert out.num_vertices == 8
    corners = out.vertices[np.concatenate(out.polygons())]
    expected = CUBE_VERTS[np.concatenate(CUBE_QUADS)]
    np.testing.assert_array_equal(corners, expected)


def test_non_manifold_edge_fan_repaired() -> None:
    # Three triangles on one edge (0,1): a non-manifold fan.
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]], float)
    fan = PolyMesh.from_triangles(v, [[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    assert _edge_counts(fan).max() == 3
    out = clean_mesh(fan, CFG).mesh
    assert out.num_faces >= 1 and _edge_counts(out).max() <= 2


def test_non_manifold_vertex_split() -> None:
    # Two triangles touching at vertex 0 only (a bowtie).
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]], float)
    bowtie = PolyMesh.from_triangles(v, [[0, 1, 2], [0, 3, 4]])
    out = clean_mesh(bowtie, CFG).mesh
    assert out.num_faces == 2 and out.num_vertices == 6
    assert out.num_components() == 2
    kept = clean_mesh(bowtie, IngestConfig(repair_non_manifold=False)).mesh
    assert kept.num_vertices == 5 and kept.num_components() == 1


def test_small_components_dropped_only_when_enabled() -> None:
    speck = np.array([[3.0, 3, 3], [3.001, 3, 3], [3.0, 3.001, 3]])
    mesh = PolyMesh.from_polygons(np.concatenate([CUBE_VERTS, speck]), CUBE_QUADS + [[8, 9, 10]])
    assert clean_mesh(mesh, CFG).mesh.num_components() == 2
    dropped = clean_mesh(mesh, IngestConfig(drop_small_components=True)).mesh
    assert dropped.num_components() == 1 and dropped.face_size.tolist() == [4] * 6
    assert dropped.num_vertices == 8


def test_degenerate_is_decided_per_polygon() -> None:
    # A pentagon with three collinear corners has a null fan triangle but is kept whole;
    # a quad whose corners are all collinear is dropped.
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]], float)
    line = np.array([[0, 2, 0], [1, 2, 0], [2, 2, 0], [3, 2, 0]], float)
    mesh = PolyMesh.from_polygons(np.concatenate([v, line]), [[0, 1, 2, 3, 4], [5, 6, 7, 8]])
    out = clean_mesh(mesh, IngestConfig(repair_non_manifold=False)).mesh
    assert [p.tolist() for p in out.polygons()] == [[0, 1, 2, 3, 4]]


def test_regroup_rebuilds_and_falls_back() -> None:
    v = np.zeros((5, 3))
    penta = PolyMesh.from_polygons(v, [[0, 1, 2, 3, 4]])
    tris, pid = penta.triangulate()  # (0,1,2) (0,2,3) (0,3,4)
    whole, split = regroup(v, tris, pid)
    assert [p.tolist() for p in whole.polygons()] == [[0, 1, 2, 3, 4]] and split == 0
    last_gone, _ = regroup(v, tris[:2], pid[:2])
    assert [p.tolist() for p in last_gone.polygons()] == [[0, 1, 2, 3]]
    # Without the middle triangle the rest only touch at the apex: not one cycle.
    bowtie, split = regroup(v, tris[[0, 2]], pid[[0, 2]])
    assert [p.tolist() for p in bowtie.polygons()] == [[0, 1, 2], [0, 3, 4]] and split == 1


def test_clean_is_deterministic() -> None:
    rng = np.random.default_rng(3)
    verts = np.concatenate([CUBE_VERTS, rng.uniform(0, 1, (4, 3))])
    quads = CUBE_QUADS + [[8, 9, 10, 11], [0, 1, 3, 2]]
    a = clean_mesh(PolyMesh.from_polygons(verts, quads), CFG).mesh
    b = clean_mesh(PolyMesh.from_polygons(verts, quads), CFG).mesh
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.face_index, b.face_index)


def test_normalize_into_unit_cube() -> None:
    rng = np.random.default_rng(7)
    v = rng.normal(size=(50, 3)) * [3.0, 1.0, 0.2] + [10.0, -4.0, 2.0]
    m = normalize(PolyMesh.from_triangles(v, [[0, 1, 2]]))
    lo, hi = m.vertices.min(0), m.vertices.max(0)
    assert lo.min() >= -0.5 and hi.max() <= 0.5
    np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=1e-12)
    assert (hi - lo).max() == pytest.approx(1.0)
    assert np.argmax(hi - lo) == 0  # the longest (x) axis spans the cube
    with pytest.raises(DegenerateMeshError):
        normalize(PolyMesh.from_triangles(np.ones((3, 3)), [[0, 1, 2]]))


def test_one_normalisation_and_one_degenerate_error() -> None:
    """The metrics' unit box is the ingest normalisation, and a point-sized mesh raises the
    same DegenerateMeshError class that VDF sampling raises."""
    rng = np.random.default_rng(3)
    v = rng.normal(size=(40, 3)) * [0.3, 2.0, 1.0] - [5.0, 0.0, 7.0]
    mesh = PolyMesh.from_triangles(v, [[0, 1, 2]])
    np.testing.assert_array_equal(normalize_unit_box(v), normalize(mesh).vertices)
    assert vdf.DegenerateMeshError is DegenerateMeshError
    with pytest.raises(DegenerateMeshError, match="pred has a zero-size bounding box"):
        normalize_unit_box(np.ones((3, 3)), "pred")
