"""Face recovery (edges -> polygons): spurious-cycle rejection, manifoldness, orientation,
invariance, edge probabilities, bad input, and the F1 bar on the real meshes."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import trimesh

from lato2.config.topo import TopoConfig
from lato2.mesh.obj import load_obj
from lato2.mesh.polymesh import PolyMesh
from lato2.metrics.sets import canonical_polygon, polygon_prf
from lato2.topology import recover_faces, write_recovered
from lato2.topology.edges import canonical_edges
from lato2.topology.graph import build_graph
from lato2.topology.reference import load_reference, mesh_files, reference_polygons

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"  # committed test meshes that data/raw lacks (README there)
# the development machines' full mesh set, beside the repo: only the one optional test below
# reads it, and skips where it is absent
SHARED = ROOT.parent / "shared" / "meshes"
BAR_SIDES = TopoConfig().max_face_sides  # the pipeline's setting (the real meshes hold n-gons)


def _canon(faces: list[list[int]]) -> set[tuple[int, ...]]:
    return {canonical_polygon(f) for f in faces}


def _edges(faces: list[list[int]]) -> np.ndarray:
    return PolyMesh.from_polygons(np.zeros((1 + max(max(f) for f in faces), 3)), faces).edges()


def _octahedron() -> tuple[np.ndarray, list[list[int]]]:
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])
    f = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]
    return v, f


def _cube() -> tuple[np.ndarray, list[list[int]]]:
    v = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    f = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    return v, f


def _grid(n: int, m: int) -> tuple[np.ndarray, list[list[int]]]:
    jj, ii = np.meshgrid(np.arange(m + 1), np.arange(n + 1))
    v = np.stack([ii.ravel(), jj.ravel(), np.zeros(ii.size)], 1).astype(float)
    idx = lambda i, j: i * (m + 1) + j  # noqa: E731
    f = [
        [idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)]
        for i in range(n)
        for j in range(m)
    ]
    return v, f


def test_octahedron_gives_its_eight_triangles() -> None:
    v, f = _octahedron()
    got = recover_faces(v, _edges(f))
    assert _canon(got) == _canon(f)


def test_cube_gives_six_quads_and_no_triangles() -> None:
    v, f = _cube()
    got = recover_faces(v, _edges(f))
    assert _canon(got) == _canon(f)
    assert all(len(p) == 4 for p in got)


def test_quad_grid_gives_its_quads() -> None:
    v, f = _grid(5, 7)
    assert _canon(recover_faces(v, _edges(f))) == _canon(f)


def test_open_triangle_fan() -> None:
    ang = np.linspace(0, np.pi, 6)
    v = np.vstack([[0, 0, 0], np.stack([np.cos(ang), np.sin(ang), 0 * ang], 1)])
    f = [[0, i, i + 1] for i in range(1, 6)]
    assert _canon(recover_faces(v, _edges(f))) == _canon(f)


def test_tetrahedron_patch_rejects_the_outer_triangle() -> None:
    # a triangle split by an inner vertex: four 3-cycles, only the three small ones are faces
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, 0.35, 0.05]])
    f = [[0, 1, 3], [1, 2, 3], [2, 0, 3]]
    got = recover_faces(v, _edges(f))
    assert _canon(got) == _canon(f)
    assert canonical_polygon([0, 1, 2]) not in _canon(got)


def _sphere() -> tuple[np.ndarray, list[list[int]]]:
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=2)
    return np.asarray(s.vertices), np.asarray(s.faces).tolist()


def test_closed_mesh_is_manifold_and_consistently_wound() -> None:
    v, f = _sphere()
    got = recover_faces(v, _edges(f))
    assert _canon(got) == _canon(f)
    directed = Counter((a, b) for p in got for a, b in zip(p, p[1:] + p[:1], strict=True))
    assert max(directed.values()) == 1  # each directed edge once: consistent winding
    undirected = Counter((min(a, b), max(a, b)) for a, b in directed)
    assert set(undirected.values()) == {2}  # closed and edge-manifold
    # outward: positive signed volume
    x = v[np.array(got)]
    assert np.einsum("ij,ij->i", x[:, 0], np.cross(x[:, 1], x[:, 2])).sum() > 0


def test_each_edge_bounds_at_most_two_faces_on_real_mesh() -> None:
    m = load_obj(DATA / "quaternius_farm_buildings_windmill.obj")
    got = recover_faces(m.vertices, m.edges(), max_face_sides=BAR_SIDES)
    use = Counter(
        (min(a, b), max(a, b)) for p in got for a, b in zip(p, p[1:] + p[:1], strict=True)
    )
    assert max(use.values()) <= 2
    assert all(len(set(p)) == len(p) for p in got)


def _octagonal_prism() -> tuple[np.ndarray, list[list[int]]]:
    """Bottom octagon, eight side quads, and a top split by one chord into two pentagons: the
    chord has no small face on either side, and its end points touch only n-gons there."""
    ang = np.arange(8) * np.pi / 4
    ring = np.stack([np.cos(ang), np.sin(ang), np.zeros(8)], 1)
    v = np.vstack([ring, ring + [0.0, 0.0, 1.0]])
    sides = [[i, (i + 1) % 8, 8 + (i + 1) % 8, 8 + i] for i in range(8)]
    f = sides + [list(range(7, -1, -1)), [8, 9, 10, 11, 12], [12, 13, 14, 15, 8]]
    return v, f


def _directed_once(faces: list[list[int]]) -> bool:
    directed = Counter((a, b) for p in faces for a, b in zip(p, p[1:] + p[:1], strict=True))
    return max(directed.values()) == 1


def test_adjacent_ngons_are_recovered_and_wound() -> None:
    v, f = _octagonal_prism()
    got = recover_faces(v, _edges(f), max_face_sides=8)
    assert _canon(got) == _canon(f)
    assert _directed_once(got)
    # at the default of 4 sides only the quads come back; the n-gon gaps stay open
    assert _canon(recover_faces(v, _edges(f))) == _canon(f[:8])


def test_rim_of_an_open_patch_stays_open() -> None:
    # the 8-cycle around a flat 2x2 quad patch is planar and short, but it folds over the
    # patch: a boundary, not a face
    v, f = _grid(2, 2)
    assert _canon(recover_faces(v, _edges(f), max_face_sides=12)) == _canon(f)


def test_holes_in_a_triangle_mesh_stay_open() -> None:
    v, f = _sphere()
    far = int(np.argmax(v[:, 2]))
    fan = [i for i, p in enumerate(f) if far in p]  # a pentagon hole
    a, b = f[int(np.argmin(v[np.array(f)][:, :, 2].max(1)))][:2]
    pair = [i for i, p in enumerate(f) if a in p and b in p]  # a quad hole
    holed = [p for i, p in enumerate(f) if i not in fan + pair]
    got = recover_faces(v, _edges(holed), max_face_sides=12)
    assert _canon(got) == _canon(holed)  # no polygon over either hole
    # a quad-dominant mesh keeps such an outline as a face: its neighbours are quads
    v, q = _cube()
    assert _canon(recover_faces(v, _edges(q[1:]), max_face_sides=12)) == _canon(q)


def test_face_set_is_invariant_to_vertex_permutation() -> None:
    v, f = _sphere()
    cube_v, cube_f = _cube()
    v = np.vstack([v, cube_v + 3.0])
    f = f + [[i + len(v) - 8 for i in p] for p in cube_f]
    e = _edges(f)
    perm = np.random.default_rng(0).permutation(len(v))
    inv = np.argsort(perm)  # new index of old vertex i is inv[i]
    got = recover_faces(v, e)
    got_p = recover_faces(v[perm], inv[e])
    assert _canon([[int(perm[i]) for i in p] for p in got_p]) == _canon(got)
    v, f = _octagonal_prism()
    e = _edges(f)
    perm = np.random.default_rng(1).permutation(len(v))
    inv = np.argsort(perm)
    got_p = recover_faces(v[perm], inv[e], max_face_sides=8)
    assert _canon([[int(perm[i]) for i in p] for p in got_p]) == _canon(f)


def test_low_probability_chord_does_not_split_a_quad() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    e = np.array([[0, 1], [1, 2], [2, 3], [0, 3], [0, 2]])
    high = recover_faces(v, e, edge_prob=np.array([0.9, 0.9, 0.9, 0.9, 0.9]))
    low = recover_faces(v, e, edge_prob=np.array([0.9, 0.9, 0.9, 0.9, 0.1]))
    assert _canon(high) == _canon([[0, 1, 2], [0, 2, 3]])
    assert _canon(low) == _canon([[0, 1, 2, 3]])


def test_empty_and_degenerate_inputs() -> None:
    v = np.random.default_rng(1).random((5, 3))
    assert recover_faces(v, np.zeros((0, 2), np.int64)) == []
    assert recover_faces(np.zeros((0, 3)), np.zeros((0, 2), np.int64)) == []
    # a triangle plus isolated vertices and a dangling edge
    got = recover_faces(v, np.array([[0, 1], [1, 2], [0, 2], [2, 3]]))
    assert _canon(got) == _canon([[0, 1, 2]])


@pytest.mark.parametrize(
    "edges, prob, match",
    [
        (np.array([[0, 9]]), None, "out of range"),
        (np.array([[1, 1]]), None, "self-loop"),
        (np.array([0, 1, 2]), None, r"\[E,2\]"),
        (np.array([[0.0, 1.0]]), None, "integers"),
        (np.array([[0, 1]]), np.array([1.5]), "within"),
        (np.array([[0, 1]]), np.array([0.5, 0.5]), "shape"),
    ],
)
def test_bad_input_raises(edges: np.ndarray, prob: np.ndarray | None, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        recover_faces(np.zeros((3, 3)), edges, edge_prob=prob)


@pytest.mark.parametrize(
    "edges, match",
    [
        (np.array([[0, 3]]), "out of range"),
        (np.array([[2, 2]]), "self loop"),
        (np.array([[[0, 1]]]), r"\[E,2\]"),
        (np.array([[0.0, 1.0]]), "integers"),
    ],
)
def test_one_edge_check_for_faces_and_tvae(edges: np.ndarray, match: str) -> None:
    """Face recovery's graph and the T-VAE's canonical_edges refuse the same input alike."""
    with pytest.raises(ValueError, match=match) as from_graph:
        build_graph(3, edges)
    with pytest.raises(ValueError, match=match) as from_canon:
        canonical_edges(edges, 3)
    assert str(from_graph.value) == str(from_canon.value)
    e = np.array([[2, 0], [0, 1], [0, 2], [1, 0]])
    np.testing.assert_array_equal(canonical_edges(e, 3), [[0, 1], [0, 2]])
    np.testing.assert_array_equal(build_graph(3, e).edges, canonical_edges(e, 3))


def test_glb_reference_is_welded_across_seams(tmp_path: Path) -> None:
    box = trimesh.creation.box()
    box.unmerge_vertices()  # 36 vertices: every triangle has its own corners, as at UV seams
    path = tmp_path / "box.glb"
    path.write_bytes(box.export(file_type="glb"))
    m = load_reference(path)
    assert (m.num_vertices, m.num_faces, len(m.edges())) == (8, 12, 18)
    assert m.is_watertight()
    assert len(reference_polygons(m)) == 12


def test_write_recovered_round_trips_quads(tmp_path: Path) -> None:
    v, f = _cube()
    poly = PolyMesh.from_polygons(v, recover_faces(v, _edges(f)))
    tri = write_recovered(tmp_path / "p.obj", tmp_path / "t.obj", poly)
    assert _canon(load_obj(tmp_path / "p.obj").polygons()) == _canon(f)  # quads kept
    assert load_obj(tmp_path / "t.obj").counts() == {"num_tri": 12, "num_quad": 0, "num_ngon": 0}
    assert poly.num_faces == 6 and tri.num_faces == 12


def _set_f1(folder: Path) -> list[float]:
    out = []
    for path in mesh_files(folder):
        m = load_reference(path)
        got = recover_faces(m.vertices, m.edges(), max_face_sides=BAR_SIDES)
        out.append(polygon_prf(got, reference_polygons(m)).f1)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("folder", [ROOT / "data" / "raw", SHARED], ids=["data_raw", "shared"])
def test_ground_truth_edges_recover_faces_f1_bar(folder: Path) -> None:
    if folder == SHARED and not mesh_files(SHARED):
        pytest.skip(f"optional: the shared mesh set is not present at {SHARED}")
    assert len(mesh_files(folder)) >= 20  # data/raw: committed, never skipped
    f1 = _set_f1(folder)
    assert np.mean(f1) >= 0.99, f"mean face F1 {np.mean(f1):.4f} (min {min(f1):.4f})"


def test_all_weak_edge_probabilities_neither_crash_nor_lose_faces() -> None:
    """A T-VAE with a low decode threshold can return only edges below topo.weak_edge_prob;
    such a graph once crashed in is_wedge (empty rotation system)."""
    mesh = load_obj(ROOT / "data" / "raw" / "quaternius_animals_red_fox.obj")
    v, e = mesh.vertices, mesh.edges()
    weak = np.full(len(e), 0.45)
    got = _canon(recover_faces(v, e, weak, max_face_sides=32))
    assert got and got == _canon(recover_faces(v, e, None, max_face_sides=32))
