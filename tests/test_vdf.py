"""VDF sampling invariants: points on their face/edge, exact raw displacements, canonical
order, unit normals, the four-way split and what each mode weights by."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from lato2.data.adjacency import edge_adjacency
from lato2.data.vdf import MODES, DegenerateMeshError, sample_vdf
from lato2.mesh.normalize import normalize
from lato2.mesh.obj import load_obj
from lato2.mesh.polymesh import PolyMesh
from tests.badmeshes import CUBE_QUADS, CUBE_VERTS

K = 4000
RAW = Path(__file__).resolve().parents[1] / "data" / "raw"  # committed meshes


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def _fish() -> PolyMesh:
    """Real control mesh: triangles, quads and n-gons."""
    return normalize(load_obj(RAW / "oded_fish_control_mesh.obj"))


def _open_grid() -> PolyMesh:
    """A 3x3 patch of quads (boundary and interior edges) on a bumpy surface."""
    xs = np.linspace(-0.4, 0.4, 4)
    v = np.array([[x, y, 0.1 * np.sin(7 * x + 3 * y)] for y in xs for x in xs])
    quads = [
        [r * 4 + c, r * 4 + c + 1, r * 4 + c + 5, r * 4 + c + 4] for r in range(3) for c in range(3)
    ]
    return PolyMesh.from_polygons(v, quads)


def _cube() -> PolyMesh:
    return PolyMesh.from_polygons((CUBE_VERTS - 0.5) * 0.8, CUBE_QUADS)


MESHES = {"fish": _fish, "grid": _open_grid, "cube": _cube}


def _targets(mesh: PolyMesh, sample) -> tuple[np.ndarray, np.ndarray]:
    """Raw-mode targets p + d_j [K,3,3] and the index of the nearest mesh vertex [K,3]."""
    tgt = sample.points[:, None, :] + sample.vdf.reshape(-1, 3, 3)
    _, idx = cKDTree(mesh.vertices).query(tgt.reshape(-1, 3))
    return tgt, idx.reshape(-1, 3)


def _lex_sorted(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise: is a <= b in (x, y, z) order."""
    lt = np.zeros(len(a), bool)
    eq = np.ones(len(a), bool)
    for c in range(3):
        lt |= eq & (a[:, c] < b[:, c])
        eq &= a[:, c] == b[:, c]
    return lt | eq


@pytest.mark.parametrize("name", sorted(MESHES))
def test_same_rng_same_arrays(name: str) -> None:
    mesh = MESHES[name]()
    a, b = sample_vdf(mesh, K, _rng(3), True), sample_vdf(mesh, K, _rng(3), True)
    c = sample_vdf(mesh, K, _rng(4), True)
    for field in ("points", "normals", "vdf", "mode"):
        assert np.array_equal(getattr(a, field), getattr(b, field))
    assert not np.array_equal(a.points, c.points)


@pytest.mark.parametrize("name", sorted(MESHES))
def test_shapes_modes_and_unit_normals(name: str) -> None:
    s = sample_vdf(MESHES[name](), K, _rng(), True)
    raw = sample_vdf(MESHES[name](), K, _rng(), False)
    assert s.points.shape == (K, 3) and s.normals.shape == (K, 3) and s.vdf.shape == (K, 9)
    assert {s.points.dtype, s.normals.dtype, s.vdf.dtype} == {np.dtype(np.float32)}
    assert np.bincount(s.mode, minlength=len(MODES)).tolist() == [K // 4] * 4
    assert (np.diff(s.mode.astype(int)) >= 0).all()
    assert np.allclose(np.linalg.norm(s.normals, axis=1), 1, atol=1e-5)
    far = np.linalg.norm(raw.vdf.reshape(-1, 3, 3), axis=2) > 1e-3  # eps matters below
    assert far.mean() > 0.9
    assert np.allclose(np.linalg.norm(s.vdf.reshape(-1, 3, 3), axis=2)[far], 1, atol=1e-5)


@pytest.mark.parametrize("name", sorted(MESHES))
def test_face_points_lie_in_their_triangle_with_exact_displacements(name: str) -> None:
    mesh = MESHES[name]()
    s = sample_vdf(mesh, K, _rng(), False)
    face = s.mode < 2
    tgt, idx = _targets(mesh, s)
    # p + d_j is exactly a mesh vertex (float32).
    assert np.abs(tgt[face] - mesh.vertices.astype(np.float32)[idx[face]]).max() <= 1e-6
    tris, _ = mesh.triangulate()
    tri_sets = {frozenset(t) for t in tris.tolist()}
    assert all(frozenset(t) in tri_sets for t in idx[face].tolist())
    a, b, c = (tgt[face][:, j].astype(np.float64) for j in range(3))
    p = s.points[face].astype(np.float64)
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert np.abs(((p - a) * n).sum(axis=1)).max() < 1e-6  # on the plane
    # inside: the three sub-triangle areas add up to the triangle's
    sub = sum(np.linalg.norm(np.cross(q - p, r - p), axis=1) for q, r in ((a, b), (b, c), (c, a)))
    assert np.allclose(sub, np.linalg.norm(np.cross(b - a, c - a), axis=1), rtol=1e-4, atol=1e-9)
    # face normal, winding included
    assert np.allclose(
        (s.normals[face] * _winding_normals(mesh, idx[face])).sum(axis=1), 1, atol=1e-5
    )
    # canonical order: sorted by position
    assert _lex_sorted(tgt[face][:, 0], tgt[face][:, 1]).all()
    assert _lex_sorted(tgt[face][:, 1], tgt[face][:, 2]).all()


def _winding_normals(mesh: PolyMesh, corner_idx: np.ndarray) -> np.ndarray:
    """Unit normal, in the mesh's winding, of the fan triangle with these corners."""
    tris, _ = mesh.triangulate()
    lookup = {frozenset(t): t for t in tris.tolist()}
    t = np.array([lookup[frozenset(c)] for c in corner_idx.tolist()])
    v = mesh.vertices
    n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _fan_neighbours(mesh: PolyMesh) -> dict[tuple[int, int], list[tuple[int, int, int]]]:
    """Brute force: polygon edge -> fan triangles (in winding) of its polygons containing it."""
    tris, poly = mesh.triangulate()
    out: dict[tuple[int, int], list[tuple[int, int, int]]] = {}
    for pid, p in enumerate(mesh.polygons()):
        ring = p.tolist()
        for a, b in zip(ring, ring[1:] + ring[:1], strict=True):
            for t in tris[poly == pid].tolist():
                if a in t and b in t:
                    out.setdefault((min(a, b), max(a, b)), []).append(tuple(t))
    return out


@pytest.mark.parametrize("name", sorted(MESHES))
def test_edge_points_lie_on_polygon_edges_with_opposite_midpoint(name: str) -> None:
    mesh = MESHES[name]()
    s = sample_vdf(mesh, K, _rng(), False)
    edge = s.mode >= 2
    tgt, idx = _targets(mesh, s)
    v32 = mesh.vertices.astype(np.float32)
    ends = idx[edge][:, :2]
    assert np.abs(tgt[edge][:, :2] - v32[ends]).max() <= 1e-6
    polygon_edges = {tuple(e) for e in mesh.edges().tolist()}
    assert all(tuple(sorted(e)) in polygon_edges for e in ends.tolist())  # never a diagonal
    assert _lex_sorted(tgt[edge][:, 0], tgt[edge][:, 1]).all()
    a, b, p = tgt[edge][:, 0], tgt[edge][:, 1], s.points[edge]
    cross = np.linalg.norm(np.cross(b - a, p - a), axis=1) / np.linalg.norm(b - a, axis=1)
    assert cross.max() < 1e-6  # on the line ...
    t = ((p - a) * (b - a)).sum(axis=1) / ((b - a) ** 2).sum(axis=1)
    assert t.min() >= -1e-6 and t.max() <= 1 + 1e-6  # ... between the endpoints
    neighbours = _fan_neighbours(mesh)
    v = mesh.vertices
    for (i, j), third, n in zip(ends.tolist(), tgt[edge][:, 2], s.normals[edge], strict=True):
        tris = neighbours[(min(i, j), max(i, j))][:2]
        opp = [next(k for k in t if k not in (i, j)) for t in tris]
        assert np.allclose(third, v[opp].mean(axis=0), atol=1e-6)
        normals = [np.cross(v[t[1]] - v[t[0]], v[t[2]] - v[t[0]]) for t in tris]
        expect = sum(x / np.linalg.norm(x) for x in normals)
        assert np.allclose(n, expect / np.linalg.norm(expect), atol=1e-5)


def test_boundary_edges_use_their_single_face() -> None:
    mesh = _open_grid()
    s = sample_vdf(mesh, K, _rng(), False)
    tgt, idx = _targets(mesh, s)
    boundary = {e for e, t in _fan_neighbours(mesh).items() if len(t) == 1}
    on_boundary = np.array([tuple(sorted(e)) in boundary for e in idx[:, :2].tolist()])
    sel = (s.mode >= 2) & on_boundary
    assert sel.sum() > 50
    # The third target is an actual mesh vertex (the one opposite), not a midpoint.
    assert np.abs(tgt[sel][:, 2] - mesh.vertices.astype(np.float32)[idx[sel][:, 2]]).max() <= 1e-6


def test_normalized_vdf_is_the_unit_raw_vdf() -> None:
    mesh = _fish()
    raw, unit = sample_vdf(mesh, K, _rng(5), False), sample_vdf(mesh, K, _rng(5), True)
    assert np.array_equal(raw.points, unit.points)
    d = raw.vdf.reshape(-1, 3, 3)
    assert np.allclose(
        unit.vdf.reshape(-1, 3, 3), d / (np.linalg.norm(d, axis=2, keepdims=True) + 1e-8), atol=1e-6
    )


def test_canonical_order_ignores_winding() -> None:
    tri = PolyMesh.from_polygons(
        [[-0.4, -0.3, 0.0], [0.4, -0.2, 0.1], [0.0, 0.4, -0.1], [0.1, 0.0, 0.4]],
        [[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]],
    )
    flipped_faces = tri.face_index.reshape(-1, 3).copy()
    flipped_faces[1] = flipped_faces[1][::-1]
    flipped = PolyMesh.from_triangles(tri.vertices, flipped_faces)
    a, b = sample_vdf(tri, K, _rng(2), True), sample_vdf(flipped, K, _rng(2), True)
    assert np.array_equal(a.points, b.points)
    assert np.array_equal(a.vdf, b.vdf)
    # Only the normals of points on the flipped face change, and only in sign.
    _, idx = _targets(tri, sample_vdf(tri, K, _rng(2), False))
    on_flipped = (a.mode < 2) & np.array([set(t) == {0, 1, 3} for t in idx.tolist()])
    assert on_flipped.sum() > 0
    assert np.allclose(a.normals[on_flipped], -b.normals[on_flipped])
    same = a.mode < 2
    same[on_flipped] = False
    assert np.array_equal(a.normals[same], b.normals[same])


def _two_triangles() -> PolyMesh:
    """Two separate triangles with area ratio 9:1 (big one scaled by 3)."""
    small = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])
    return PolyMesh.from_polygons(
        np.concatenate([small * 3 - 0.4, small + 0.2]), [[0, 1, 2], [3, 4, 5]]
    )


def test_modes_weight_by_area_length_or_uniformly() -> None:
    mesh = _two_triangles()
    n = 40000
    s = sample_vdf(mesh, n, _rng(), False)
    on_big = s.points[:, 0] < 0
    frac = [on_big[s.mode == m].mean() for m in range(4)]
    assert abs(frac[0] - 0.9) < 0.02  # area-weighted
    assert abs(frac[1] - 0.5) < 0.02  # each face equally likely
    assert abs(frac[2] - 0.75) < 0.02  # length-weighted: perimeters 3:1
    assert abs(frac[3] - 0.5) < 0.02  # each edge equally likely


def test_degenerate_faces_get_no_points_and_no_nan() -> None:
    v = np.array([[-0.4, 0, 0], [0.4, 0, 0], [0, 0.4, 0], [0.0, 0, 0]])  # 3 lies on edge 0-1
    mesh = PolyMesh.from_polygons(v, [[0, 1, 2], [0, 3, 1]])
    s = sample_vdf(mesh, K, _rng(), False)
    assert np.isfinite(s.normals).all() and np.isfinite(s.vdf).all()
    _, idx = _targets(mesh, s)
    assert not any(set(t) == {0, 1, 3} for t in idx[s.mode < 2].tolist())
    # Edge 0-3 only touches the zero-area triangle: it is never sampled.
    assert not any(set(e) == {0, 3} for e in idx[s.mode >= 2][:, :2].tolist())


def test_zero_area_mesh_and_bad_counts_are_errors() -> None:
    flat = PolyMesh.from_polygons([[-0.4, 0, 0], [0.4, 0, 0], [0.0, 0, 0]], [[0, 1, 2]])
    with pytest.raises(DegenerateMeshError):
        sample_vdf(flat, K, _rng(), True)
    with pytest.raises(ValueError, match="multiple of 4"):
        sample_vdf(_cube(), 10, _rng(), True)


def test_edge_adjacency_matches_polymesh_edges() -> None:
    mesh = _fish()
    tris, _ = mesh.triangulate()
    adj = edge_adjacency(mesh, np.ones(len(tris), bool))
    assert np.array_equal(adj.edges, mesh.edges())
    assert (adj.tri[:, 0] >= 0).all()


def test_cancelling_edge_normals_fall_back_to_the_first_face() -> None:
    """A sheet folded flat with inconsistent winding: the two face normals sum to zero."""
    v = np.array([[-0.4, 0, 0], [0.4, 0, 0], [0.0, 0.4, 0], [0.2, 0.3, 0]])
    mesh = PolyMesh.from_polygons(v, [[0, 1, 2], [1, 0, 3]])
    s = sample_vdf(mesh, K, _rng(), False)
    _, idx = _targets(mesh, s)
    shared = (s.mode >= 2) & np.array([set(e) == {0, 1} for e in idx[:, :2].tolist()])
    assert shared.sum() > 0
    assert np.allclose(s.normals[shared], [0, 0, 1])
