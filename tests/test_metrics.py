"""lato2.metrics against brute-force references, closed forms and edge-case conventions."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from lato2.grid import cell_centers, voxelize
from lato2.mesh.polymesh import PolyMesh
from lato2.metrics import (
    NearestPairs,
    canonical_edges,
    canonical_polygon,
    canonical_polygons,
    normalize_unit_box,
    polygon_prf,
    sample_surface,
    set_prf,
    surface_metrics,
    vertex_metrics,
)
from lato2.metrics.surface import mesh_stream

# ---------------------------------------------------------------- references


def brute_scores(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """CD-L1, CD-L2, HD from the full pairwise distance matrix."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    ab, ba = d.min(axis=1), d.min(axis=0)
    return {
        "cd_l1": (ab.mean() + ba.mean()) / 2,
        "cd_l2": ((ab**2).mean() + (ba**2).mean()) / 2,
        "hd": max(ab.max(), ba.max()),
        "i_ab": d.argmin(axis=1),
        "i_ba": d.argmin(axis=0),
    }


def ref_prf(pred: set, gt: set) -> tuple[float, float, float, float]:
    if not pred and not gt:
        return 1.0, 1.0, 1.0, 1.0
    tp = len(pred & gt)
    p = tp / len(pred) if pred else 0.0
    r = tp / len(gt) if gt else 0.0
    f1 = 2 * p * r / (p + r) if p + r else 0.0
    return p, r, f1, tp / len(pred | gt)


def dihedral_min(poly: list[int]) -> tuple[int, ...]:
    """Reference canonical form: lexicographic minimum over all rotations and reflections."""
    k = len(poly)
    variants = [tuple(poly[(s + i) % k] for i in range(k)) for s in range(k)]
    rev = poly[::-1]
    variants += [tuple(rev[(s + i) % k] for i in range(k)) for s in range(k)]
    return min(variants)


def cube(half: float = 0.25) -> PolyMesh:
    v = np.array(list(itertools.product([-half, half], repeat=3)), dtype=np.float64)
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    return PolyMesh.from_polygons(v, quads)


def random_mesh(rng: np.random.Generator, nv: int = 30, nt: int = 40):
    v = rng.uniform(-0.5, 0.5, (nv, 3))
    t = np.stack([rng.choice(nv, 3, replace=False) for _ in range(nt)])
    return v, t


# ---------------------------------------------------------------- distance core


def test_nearest_pairs_match_brute_force() -> None:
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(57, 3)), rng.normal(size=(43, 3))
    nn, ref = NearestPairs.between(a, b), brute_scores(a, b)
    for key in ("cd_l1", "cd_l2", "hd"):
        assert getattr(nn, key) == pytest.approx(ref[key], rel=1e-12)
    np.testing.assert_array_equal(nn.i_ab, ref["i_ab"])
    np.testing.assert_array_equal(nn.i_ba, ref["i_ba"])
    swapped = NearestPairs.between(b, a)
    assert (swapped.cd_l1, swapped.cd_l2, swapped.hd) == pytest.approx((nn.cd_l1, nn.cd_l2, nn.hd))


@pytest.mark.parametrize(
    "a, b",
    [
        (np.zeros((0, 3)), np.ones((2, 3))),
        (np.ones((2, 2)), np.ones((2, 3))),
        ([[0, 0, np.nan]], [[0, 0, 0]]),
    ],
)
def test_nearest_pairs_reject_bad_sets(a, b) -> None:
    with pytest.raises(ValueError):
        NearestPairs.between(np.asarray(a, float), np.asarray(b, float))


# ---------------------------------------------------------------- surface sampling


def test_sampler_is_area_weighted_and_on_surface() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [2, 0, 1], [0, 2, 1]], float)
    t = np.array([[0, 1, 2], [3, 4, 5]])  # areas 0.5 and 2.0 -> shares 0.2 / 0.8
    p, n = sample_surface(v, t, 20000, np.random.default_rng(0))
    upper = p[:, 2] > 0.5
    assert upper.mean() == pytest.approx(0.8, abs=0.02)
    # inside each triangle: x, y >= 0 and x + y <= leg length
    lo = p[~upper]
    assert (lo[:, :2] >= 0).all() and (lo[:, :2].sum(1) <= 1 + 1e-12).all()
    assert np.allclose(lo[:, 2], 0) and np.allclose(p[upper][:, 2], 1)
    # uniform inside: the sample mean approaches the centroid
    assert lo[:, :2].mean(0) == pytest.approx([1 / 3, 1 / 3], abs=0.01)
    np.testing.assert_allclose(np.abs(n[:, 2]), 1.0)


def test_sampler_never_picks_zero_area_triangles() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 2, 2]], float)
    t = np.array([[0, 0, 1], [0, 1, 2], [3, 3, 3]])
    p, _ = sample_surface(v, t, 5000, np.random.default_rng(3))
    assert np.allclose(p[:, 2], 0) and (p[:, :2].sum(1) <= 1 + 1e-12).all()


# ---------------------------------------------------------------- surface metrics


def test_surface_metrics_match_brute_force_on_samples() -> None:
    rng = np.random.default_rng(7)
    (va, ta), (vb, tb) = random_mesh(rng), random_mesh(rng)
    s = surface_metrics((va, ta), (vb, tb), num_points=300, seed=11)
    pa, na = sample_surface(va, ta, 300, mesh_stream(11, va, ta))
    pb, nb = sample_surface(vb, tb, 300, mesh_stream(11, vb, tb))
    ref = brute_scores(pa, pb)
    nc = (
        np.abs((na * nb[ref["i_ab"]]).sum(1)).mean() + np.abs((nb * na[ref["i_ba"]]).sum(1)).mean()
    ) / 2
    assert s.cd_l1 == pytest.approx(ref["cd_l1"], rel=1e-12)
    assert s.cd_l2 == pytest.approx(ref["cd_l2"], rel=1e-12)
    assert s.hd == pytest.approx(ref["hd"], rel=1e-12)
    assert s.nc == pytest.approx(nc, rel=1e-12)
    assert 0 < s.nc < 1


def test_identical_meshes_score_perfectly() -> None:
    mesh = cube()
    tris = mesh.triangulate()[0]
    s = surface_metrics(mesh, (mesh.vertices, tris), num_points=2000, seed=0)
    assert (s.cd_l1, s.cd_l2, s.hd) == (0.0, 0.0, 0.0)
    assert s.nc == pytest.approx(1.0, abs=1e-12)


def test_parallel_squares_closed_form() -> None:
    d = 0.05
    v = np.array([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0]])
    a = PolyMesh.from_polygons(v, [[0, 1, 2, 3]])
    b = a.with_vertices(v + [0, 0, d])
    s = surface_metrics(a, b, num_points=4000, seed=4)
    # every NN distance is sqrt(d^2 + r^2), r the in-plane gap to the nearest sample: the
    # sampling floor, E[r^2] ~ 1/(pi n), adds well under 2% at this density
    assert d < s.cd_l1 < 1.02 * d
    assert d * d < s.cd_l2 < 1.04 * d * d
    assert s.hd > d
    assert s.nc == pytest.approx(1.0, abs=1e-12)


def test_surface_metrics_symmetric_and_deterministic() -> None:
    rng = np.random.default_rng(2)
    a, b = random_mesh(rng), random_mesh(rng)
    ab = surface_metrics(a, b, num_points=500, seed=5)
    assert surface_metrics(b, a, num_points=500, seed=5) == ab
    assert surface_metrics(a, b, num_points=500, seed=5) == ab
    g1, g2 = np.random.default_rng(5), np.random.default_rng(5)
    first = surface_metrics(a, b, num_points=500, seed=g1)
    assert surface_metrics(a, b, num_points=500, seed=g2) == first
    assert surface_metrics(a, b, num_points=500, seed=g1) != first  # the generator advanced
    assert surface_metrics(a, b, num_points=500, seed=6) != ab


def test_sharing_the_gt_face_list_gives_no_advantage() -> None:
    """Two different meshes are sampled independently, so a near-copy that keeps the face list
    scores the sampling floor, like the same surface with its faces listed in another order."""
    mesh = cube()
    v, t = mesh.vertices, mesh.triangulate()[0]
    near_copy = (v + 1e-9, t)
    reordered = (v, t[::-1].copy())
    floor = surface_metrics((v, t), reordered, num_points=2000).cd_l1
    copy = surface_metrics((v, t), near_copy, num_points=2000).cd_l1
    assert floor > 0.005
    assert 0.8 < copy / floor < 1.25


def test_mesh_stream_keys_on_vertices_and_faces() -> None:
    mesh = cube()
    v, t = mesh.vertices, mesh.triangulate()[0]
    draw = mesh_stream(3, v, t).random(4)
    np.testing.assert_array_equal(mesh_stream(3, v.copy(), t.copy()).random(4), draw)
    flipped = t.copy()
    flipped[[0, 1]] = [[0, 1, 2], [1, 3, 2]]  # same square, the other diagonal
    for other in (mesh_stream(3, v, flipped), mesh_stream(3, v + 1e-12, t), mesh_stream(4, v, t)):
        assert not np.array_equal(other.random(4), draw)


def test_cd_grows_with_displacement() -> None:
    mesh = cube()
    cds = [
        surface_metrics(mesh, mesh.with_vertices(mesh.vertices + [d, 0, 0]), 1000).cd_l1
        for d in (0.01, 0.05, 0.2)
    ]
    assert cds[0] < cds[1] < cds[2]


def test_normalize_flag_undoes_similarity_transform() -> None:
    mesh = cube(0.5)
    moved = mesh.with_vertices(mesh.vertices * 3.0 + [1.0, -2.0, 5.0])
    raw = surface_metrics(mesh, moved, num_points=1000)
    norm = surface_metrics(mesh, moved, num_points=1000, normalize=True)
    box = normalize_unit_box(moved.vertices)
    tris = mesh.triangulate()[0]
    manual = surface_metrics((normalize_unit_box(mesh.vertices), tris), (box, tris), 1000)
    assert norm == manual
    assert raw.cd_l1 > 1.0 and norm.cd_l1 < 0.05
    np.testing.assert_allclose(box.min(0), -0.5)
    np.testing.assert_allclose(box.max(0), 0.5)


def test_surface_metrics_reject_degenerate_input() -> None:
    good = cube()
    empty = PolyMesh.from_polygons(np.zeros((0, 3)), [])
    flat = (np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2]], float), np.array([[0, 1, 2]]))
    point = PolyMesh.from_polygons(np.zeros((3, 3)), [[0, 1, 2]])
    with pytest.raises(ValueError, match="no faces"):
        surface_metrics(empty, good)
    with pytest.raises(ValueError, match="zero surface area"):
        surface_metrics(good, flat)
    with pytest.raises(ValueError, match="zero-size bounding box"):
        surface_metrics(point, good, normalize=True)
    with pytest.raises(ValueError, match="out of range"):
        surface_metrics((flat[0], np.array([[0, 1, 3]])), good)
    with pytest.raises(ValueError, match="int"):
        surface_metrics((flat[0], np.array([[0.0, 1.0, 2.0]])), good)
    with pytest.raises(ValueError, match="positive"):
        surface_metrics(good, good, num_points=0)
    with pytest.raises(ValueError, match="NaN"):
        surface_metrics(good.with_vertices(np.full((8, 3), np.nan)), good)
    with pytest.raises(ValueError, match="seed"):
        surface_metrics(good, good, seed=1.5)


# ---------------------------------------------------------------- vertex metrics


def test_shifted_cube_vertices_closed_form() -> None:
    d, res = 0.03, 64
    v = cube().vertices
    s = vertex_metrics(v + [d, 0, 0], v, res)
    assert s.cd_l1 == pytest.approx(d, rel=1e-12) and s.hd == pytest.approx(d, rel=1e-12)
    # 0.03 * 64 = 1.92 cells: every shifted vertex lands in a different cell
    assert (s.precision, s.recall, s.f1, s.iou) == (0.0, 0.0, 0.0, 0.0)
    same = vertex_metrics(v, v, res)
    assert (same.precision, same.recall, same.f1, same.iou, same.cd_l1, same.hd) == (
        1,
        1,
        1,
        1,
        0,
        0,
    )


def test_vertex_metrics_match_set_and_brute_force_references() -> None:
    rng = np.random.default_rng(9)
    res = 8  # coarse, so the sets overlap partly
    a, b = rng.uniform(-0.5, 0.5, (60, 3)), rng.uniform(-0.5, 0.5, (45, 3))
    s = vertex_metrics(a, b, res)
    ca = {tuple(c) for c in voxelize(a, res).tolist()}
    cb = {tuple(c) for c in voxelize(b, res).tolist()}
    p, r, f1, iou = ref_prf(ca, cb)
    assert 0 < iou < 1
    assert (s.precision, s.recall, s.f1, s.iou) == pytest.approx((p, r, f1, iou), rel=1e-12)
    ref = brute_scores(a, b)
    assert (s.cd_l1, s.hd) == pytest.approx((ref["cd_l1"], ref["hd"]), rel=1e-12)
    swapped = vertex_metrics(b, a, res)
    assert (swapped.precision, swapped.recall) == pytest.approx((s.recall, s.precision))
    assert (swapped.f1, swapped.iou, swapped.cd_l1, swapped.hd) == pytest.approx(
        (s.f1, s.iou, s.cd_l1, s.hd)
    )


def test_vertex_metrics_accept_integer_cells() -> None:
    rng = np.random.default_rng(4)
    res = 16
    ca, cb = rng.integers(0, res, (30, 3)), rng.integers(0, res, (25, 3))
    by_cells = vertex_metrics(ca, cb, res)
    by_centres = vertex_metrics(cell_centers(ca, res), cell_centers(cb, res), res)
    assert by_cells == by_centres
    with pytest.raises(ValueError, match="outside"):
        vertex_metrics(np.array([[0, 0, res]]), cb, res)


def test_vertex_metrics_empty_conventions() -> None:
    v = cube().vertices
    none = np.zeros((0, 3))
    both = vertex_metrics(none, none, 32)
    assert both.as_dict() == dict(precision=1, recall=1, f1=1, iou=1, cd_l1=0, hd=0)
    for pred, gt in ((none, v), (v, none)):
        one = vertex_metrics(pred, gt, 32)
        assert (one.precision, one.recall, one.f1, one.iou) == (0, 0, 0, 0)
        assert math.isinf(one.cd_l1) and math.isinf(one.hd)


def test_vertex_metrics_reject_points_outside_cube() -> None:
    with pytest.raises(ValueError, match="outside"):
        vertex_metrics(np.array([[0.6, 0.0, 0.0]]), np.zeros((1, 3)), 32)
    with pytest.raises(ValueError, match="res"):
        vertex_metrics(np.zeros((1, 3)), np.zeros((1, 3)), 0)


# ---------------------------------------------------------------- sets


def test_canonical_polygon_rotation_reflection_invariant() -> None:
    rng = np.random.default_rng(0)
    for k in (3, 4, 5, 7):
        for _ in range(20):
            poly = rng.choice(50, k, replace=False).tolist()
            want = dihedral_min(poly)
            for s in range(k):
                rot = poly[s:] + poly[:s]
                assert canonical_polygon(rot) == want
                assert canonical_polygon(rot[::-1]) == want
    # different cyclic orders of the same corners are different polygons
    assert canonical_polygon([0, 1, 2, 3]) != canonical_polygon([0, 2, 1, 3])


def test_canonical_polygons_vectorised_matches_scalar() -> None:
    rows = np.random.default_rng(1).permuted(np.tile(np.arange(6), (40, 1)), axis=1)
    got = canonical_polygons(rows)
    assert [tuple(r) for r in got.tolist()] == [dihedral_min(r) for r in rows.tolist()]
    with pytest.raises(ValueError, match="repeats"):
        canonical_polygons(np.array([[0, 1, 1, 2]]))
    with pytest.raises(ValueError, match="3 corners"):
        canonical_polygons(np.array([[0, 1]]))


def test_set_prf_edges_against_python_sets() -> None:
    rng = np.random.default_rng(5)
    gt = np.unique(np.sort(rng.choice(12, (30, 2)), axis=1), axis=0)
    gt = gt[gt[:, 0] != gt[:, 1]]
    pred = np.concatenate([gt[:20], rng.permutation(np.array([[0, 11], [3, 7], [9, 2]]))])
    pred = np.where(rng.random((len(pred), 1)) < 0.5, pred, pred[:, ::-1])  # random direction
    s = set_prf(pred, gt)
    ref = ref_prf({tuple(sorted(e)) for e in pred.tolist()}, {tuple(e) for e in gt.tolist()})
    assert (s.precision, s.recall, s.f1, s.iou) == pytest.approx(ref, rel=1e-12)
    assert s.recall < 1
    np.testing.assert_array_equal(canonical_edges(np.array([[5, 2]])), [[2, 5]])
    with pytest.raises(ValueError, match="repeats"):
        set_prf(np.array([[3, 3]]), gt)


def test_set_prf_faces_and_duplicates() -> None:
    gt = np.array([[0, 1, 2, 3], [4, 5, 6, 7], [0, 3, 8, 9]])
    pred = np.array([[2, 3, 0, 1], [7, 6, 5, 4], [7, 6, 5, 4], [0, 8, 3, 9]])
    s = set_prf(pred, gt)
    assert (s.tp, s.num_pred, s.num_gt) == (2, 3, 3)
    assert (s.precision, s.recall, s.f1) == pytest.approx((2 / 3, 2 / 3, 2 / 3))
    verbatim = set_prf(pred, gt, canonical=False)
    assert verbatim.tp == 0
    with pytest.raises(ValueError, match="columns"):
        set_prf(pred[:, :3], gt)
    with pytest.raises(ValueError, match="integers"):
        set_prf(pred.astype(float), gt)
    with pytest.raises(ValueError, match="polygon_prf"):
        set_prf([[0, 1, 2], [0, 1, 2, 3]], gt)


def test_set_prf_empty_conventions() -> None:
    none = np.zeros((0, 2), np.int64)
    e = np.array([[0, 1]])
    assert set_prf(none, none).as_dict() == dict(
        precision=1, recall=1, f1=1, iou=1, tp=0, num_pred=0, num_gt=0
    )
    assert set_prf(none, e).f1 == 0 and set_prf(e, none).precision == 0


def test_polygon_prf_mixed_sizes() -> None:
    gt = [[0, 1, 2, 3], [1, 4, 2], [4, 5, 6, 7, 8]]
    tri_split = [[0, 1, 2], [0, 2, 3]]  # the quad as two triangles: no match
    pred = [[8, 7, 6, 5, 4], [2, 1, 4], *tri_split]
    s = polygon_prf(pred, gt)
    p, r, f1, iou = ref_prf({dihedral_min(q) for q in pred}, {dihedral_min(q) for q in gt})
    assert (s.tp, s.num_pred, s.num_gt) == (2, 4, 3)
    assert (s.precision, s.recall, s.f1, s.iou) == pytest.approx((p, r, f1, iou))
    assert polygon_prf(PolyMesh.from_polygons(np.zeros((9, 3)), gt).polygons(), gt).f1 == 1.0
    with pytest.raises(ValueError, match="integer polygon"):
        polygon_prf([[0.0, 1.0, 2.0]], gt)
