"""The geometric refinement of a generation (`lato2.generate.refine`): farthest-point
thinning, snapping onto the condition's surface, closing short holes, and the paper's path
when they are switched off."""

from __future__ import annotations

import numpy as np

from lato2.config.generate import GenerateConfig
from lato2.generate.evaluate import boundary_edge_share
from lato2.generate.refine import (
    close_surface,
    normal_agreement,
    point_normals,
    refine_vertices,
    snap_to_points,
    spread,
    thin,
)
from lato2.mesh.polymesh import PolyMesh


def _clumped(rng: np.random.Generator) -> np.ndarray:
    """200 points in one tight clump and 50 spread over the cube."""
    return np.concatenate([rng.normal(0, 0.01, (200, 3)), rng.uniform(-0.5, 0.5, (50, 3))])


def _min_gap(x: np.ndarray) -> float:
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    return float(d[np.triu_indices(len(x), 1)].min())


def test_thin_spreads_the_kept_points_and_is_deterministic() -> None:
    x = _clumped(np.random.default_rng(0))
    t = thin(x, 40)
    assert t.shape == (40, 3)
    # every kept point is one of the candidates, no candidate twice
    assert len({tuple(r) for r in t}) == 40 and all((x == r).all(1).any() for r in t)
    # FPS keeps the spread points, where the first 40 (or 40 at random) would sit in the clump
    assert _min_gap(t) > 5 * _min_gap(x[:40])
    assert np.array_equal(thin(x, 40), t)
    assert np.array_equal(thin(x[:10], 40), x[:10])  # fewer candidates than asked: all


def test_snap_moves_vertices_onto_the_plane_of_the_points() -> None:
    rng = np.random.default_rng(1)
    uv = rng.uniform(-0.4, 0.4, (2000, 2))
    normal = np.array([1.0, 2.0, 2.0]) / 3.0
    a = np.cross(normal, [1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    pts = 0.05 * normal + uv[:, :1] * a + uv[:, 1:] * b  # a tilted plane, no normals given
    foot = 0.05 * normal + rng.uniform(-0.3, 0.3, (30, 1)) * a + rng.uniform(-0.3, 0.3, (30, 1)) * b
    off = foot + rng.uniform(-0.03, 0.03, (30, 1)) * normal
    s = snap_to_points(off, pts)
    assert np.abs((s - 0.05 * normal) @ normal).max() < 1e-9  # on the plane
    assert np.abs(s - foot).max() < 1e-9  # and moved along the normal only
    assert np.array_equal(snap_to_points(np.zeros((0, 3)), pts), np.zeros((0, 3)))


def test_refine_vertices_follows_its_params() -> None:
    rng = np.random.default_rng(2)
    cand = _clumped(rng)
    # the plane z = 0, past the candidates on every side (snapping then moves them along z)
    pts = np.c_[rng.uniform(-0.7, 0.7, (2000, 2)), np.zeros(2000)]
    paper = GenerateConfig(vertex_oversample=1, snap=False)
    assert np.array_equal(refine_vertices(cand, 40, pts, paper, True), cand)
    full = GenerateConfig(spread_iterations=0)
    r = refine_vertices(cand, 40, pts, full, True)
    assert r.shape == (40, 3) and np.abs(r[:, 2]).max() < 1e-12
    assert np.array_equal(r[:, :2], thin(cand, 40)[:, :2])
    spread_cfg = GenerateConfig(spread_iterations=3)
    sp = refine_vertices(cand, 40, pts, spread_cfg, True)
    assert np.array_equal(sp, spread(r, pts, None, 3))
    # count control by the flow alone (no decoded count): nothing to thin, still snapped
    assert len(refine_vertices(cand, 40, pts, full, False)) == len(cand)
    # a slanted cloud through the cube's corner (x + z = 0.9, x from 0.4 to 0.6): a vertex
    # at x = 0.5 below it projects to x = 0.55; the refined vertex stays in the cube (the
    # T-Flow rejects any other)
    x = rng.uniform(0.4, 0.6, 300)
    slant = np.c_[x, rng.uniform(-0.2, 0.2, 300), 0.9 - x]
    low = np.array([[0.5, 0.0, 0.3]])
    assert snap_to_points(low, slant)[0, 0] > 0.54
    assert refine_vertices(low, 1, slant, full, True).max() <= 0.5


def _plane_points(n: int = 3000) -> np.ndarray:
    rng = np.random.default_rng(5)
    return np.c_[rng.uniform(-0.45, 0.45, (n, 2)), np.zeros(n)]  # the plane z = 0


def test_spread_leaves_an_even_set_alone() -> None:
    g = np.linspace(-0.3, 0.3, 7)
    grid = np.array([[x, y, 0.0] for x in g for y in g])
    out = spread(grid, _plane_points(), None, 5)
    assert np.abs(out - grid).max() < 1e-12  # nobody is closer than the spacing: no move


def test_spread_opens_a_clump_and_keeps_the_vertices_on_the_surface() -> None:
    g = np.linspace(-0.3, 0.3, 7)
    grid = np.array([[x, y, 0.0] for x in g for y in g])
    crowd = np.r_[grid, grid[[10, 24]] + [0.004, 0.003, 0.0], grid[[24]]]  # two near, one on top
    pts = _plane_points()
    out = spread(crowd, pts, None, 3)
    assert out.shape == crowd.shape
    assert np.abs(out[:, 2]).max() < 1e-12  # still on the condition's plane
    assert _min_gap(crowd) == 0.0 and _min_gap(out) > 0.02  # spacing 0.1: the clump opened
    # the push ripples out one ring per round, and fades: the vertices three rings away
    # from both clumps move by under 1% of the spacing
    far = np.linalg.norm(grid - grid[24], axis=1) > 0.25
    far &= np.linalg.norm(grid - grid[10], axis=1) > 0.25
    assert far.sum() > 10 and np.abs(out[: len(grid)][far] - grid[far]).max() < 1e-3
    assert np.array_equal(spread(crowd, pts, None, 3), out)  # deterministic
    assert np.array_equal(spread(crowd, pts, None, 0), crowd)  # 0 rounds: off


def _closing(**rules: object) -> GenerateConfig:
    """Generation's defaults with these `generate.close` rules."""
    return GenerateConfig(close=GenerateConfig().close.model_copy(update=rules))


def _open_cube() -> PolyMesh:
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float) - 0.5
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4]]
    return PolyMesh.from_polygons(v, quads)  # the face at z = 0.5, (1, 5, 7, 3), is missing


def test_close_surface_fills_a_short_hole_and_keeps_the_rest() -> None:
    cube = _open_cube()
    assert boundary_edge_share(cube) > 0
    closed = close_surface(cube, GenerateConfig())
    assert boundary_edge_share(closed) == 0.0
    assert np.array_equal(closed.vertices, cube.vertices)
    old = {tuple(p) for p in cube.polygons()}
    assert old <= {tuple(p) for p in closed.polygons()}
    assert closed.num_faces == cube.num_faces + 1  # the missing quad, as a quad
    assert close_surface(cube, _closing(close_holes=False)) is cube
    assert close_surface(cube, _closing(max_hole_edges=3)) is cube  # loop of 4: left open


def test_close_surface_drops_generated_faces_that_cut_the_surface() -> None:
    from lato2.mesh.intersect import self_intersecting_faces

    cube = _open_cube()
    spike = np.array([[0.0, 0.0, -0.9], [0.1, 0.0, 0.1], [0.0, 0.1, 0.1]])  # through z = -0.5
    v = np.concatenate([cube.vertices, spike])
    pierced = PolyMesh.from_polygons(v, [*cube.polygons(), np.array([8, 9, 10])])
    assert self_intersecting_faces(pierced) == 2  # the spike and the bottom quad
    closed = close_surface(pierced, GenerateConfig())
    assert self_intersecting_faces(closed) == 0
    # the spike is gone, the quad it cut is a hole that the closing fills again
    assert not any(p.max() >= 8 for p in closed.polygons())
    assert boundary_edge_share(closed) == 0.0
    # with the flag off it stays (regrowing would drop it too: the fill of its own rim
    # cuts the quad)
    off = _closing(drop_self_intersecting=False, regrow_rounds=0)
    assert any(p.max() >= 8 for p in close_surface(pierced, off).polygons())


def _plate_with_flap() -> tuple[PolyMesh, np.ndarray, np.ndarray]:
    """A flat 4x4 grid of quads at z = 0, a vertical quad flap standing on its middle, and
    condition points (with normals +z) sampled on the plate only."""
    xs = np.linspace(-0.4, 0.4, 5)
    v = np.array([[x, y, 0.0] for y in xs for x in xs])
    quads = [
        [5 * y + x, 5 * y + x + 1, 5 * y + x + 6, 5 * y + x + 5] for y in range(4) for x in range(4)
    ]
    v = np.concatenate([v, [[0.0, 0.0, 0.2], [0.2, 0.0, 0.2]]])
    flap = [12, 13, 26, 25]  # on the plate's edge (0, 0)-(0.2, 0), standing up
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-0.4, 0.4, (2000, 2)), np.zeros(2000)]
    return PolyMesh.from_polygons(v, [*quads, flap]), pts, np.tile([0.0, 0.0, 1.0], (2000, 1))


def test_face_normals_and_centroids_follow_the_winding() -> None:
    mesh, _, _ = _plate_with_flap()
    n, c = mesh.face_normals(), mesh.face_centroids()
    assert np.allclose(np.abs(n[:16, 2]), 1.0) and np.allclose(np.abs(n[16]), [0, 1, 0])
    assert np.allclose(c[16], [0.1, 0.0, 0.1])
    flipped = PolyMesh.from_polygons(mesh.vertices, [p[::-1] for p in mesh.polygons()])
    assert np.allclose(flipped.face_normals(), -n)


def test_normal_agreement_scores_a_flap_low_with_or_without_normals() -> None:
    mesh, pts, nrm = _plate_with_flap()
    for normals in (nrm, point_normals(pts, None)):  # given, and estimated from the points
        a = normal_agreement(mesh, pts, normals)
        assert a[:16].min() > 0.99 and a[16] < 0.05
    bad = nrm.copy()
    bad[:10] = np.nan  # a NaN normal is estimated, not trusted
    assert np.allclose(np.abs(point_normals(pts, bad)[:, 2]), 1.0)


def test_close_surface_drops_faces_off_the_condition_surface() -> None:
    mesh, pts, nrm = _plate_with_flap()
    # the plate's rim (16 edges) stays open
    cfg = _closing(max_hole_edges=8).model_copy(update={"min_normal_agreement": 0.65})
    out = close_surface(mesh, cfg, pts, nrm)
    assert out.num_faces == 16 and not any(p.max() >= 25 for p in out.polygons())
    assert close_surface(mesh, cfg, pts, None).num_faces == 16  # bare XYZ points work too
    # off, or with no condition to judge by, the flap stays
    off = cfg.model_copy(update={"min_normal_agreement": 0.0, "off_surface": 0.0})
    assert close_surface(mesh, off, pts, nrm).num_faces == 17
    # the flap also leaves the points' surface: off_surface alone drops it
    alone = cfg.model_copy(update={"min_normal_agreement": 0.0})
    assert close_surface(mesh, alone, pts, nrm).num_faces == 16
    assert close_surface(mesh, cfg).num_faces == 17
    # the default threshold drops the flap too (its mean |cos| is far below 0.4)
    assert close_surface(mesh, _closing(max_hole_edges=8), pts, nrm).num_faces == 16
    # normals that no face agrees with (here: along the plate) drop nothing, not everything
    sideways = np.tile([1.0, 0.0, 0.0], (len(pts), 1))
    assert normal_agreement(mesh, pts, sideways).max() < 0.65
    no_gap_rule = cfg.model_copy(update={"off_surface": 0.0})  # which drops the flap anyway
    assert close_surface(mesh, no_gap_rule, pts, sideways).num_faces == 17


def test_without_unused_drops_only_the_vertices_no_face_uses() -> None:
    mesh, _, _ = _plate_with_flap()
    flat = PolyMesh.from_polygons(mesh.vertices, mesh.polygons()[:16])  # 25, 26 now unused
    out = flat.without_unused()
    assert out.num_vertices == 25 and np.array_equal(out.vertices, mesh.vertices[:25])
    assert [p.tolist() for p in out.polygons()] == [p.tolist() for p in flat.polygons()]
    assert mesh.without_unused() is mesh


def _ridge() -> tuple[PolyMesh, np.ndarray, np.ndarray]:
    """A condition shaped like a roof (two planes meeting along a ridge on the x axis) and a
    square whose corners lie on it, split by the diagonal across the ridge: only the
    diagonal along the ridge gives faces in the roof's planes."""
    v = np.array([[-0.3, 0.0, 0.1], [0.0, -0.3, 0.0], [0.3, 0.0, 0.1], [0.0, 0.3, 0.0]])
    across = PolyMesh.from_polygons(v, [[0, 1, 3], [1, 2, 3]])  # diagonal 1-3 crosses it
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.3, 0.3, (4000, 2))
    xy = xy[np.abs(xy).sum(1) <= 0.3]
    pts = np.c_[xy, 0.1 - np.abs(xy[:, 1]) / 3.0]  # roof: ridge along x at z = 0.1
    nrm = np.c_[np.zeros(len(xy)), np.sign(xy[:, 1]) / 3.0, np.ones(len(xy))]
    return across, pts, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def test_normal_flips_turn_a_pair_toward_the_condition_and_keep_the_rest() -> None:
    from lato2.topology.flips import normal_flips

    across, pts, nrm = _ridge()
    out = normal_flips(across, pts, nrm)
    assert np.array_equal(out.vertices, across.vertices) and out.num_faces == 2
    assert {tuple(sorted(p.tolist())) for p in out.polygons()} == {(0, 1, 2), (0, 2, 3)}
    assert normal_agreement(out, pts, nrm).min() > normal_agreement(across, pts, nrm).max()
    n0, n1 = across.face_normals().sum(0), out.face_normals().sum(0)
    assert n0 @ n1 > 0  # wound as before: no face turned over
    assert normal_flips(out, pts, nrm).polygons()[0].tolist() == out.polygons()[0].tolist()
    assert normal_flips(across, pts, nrm, passes=0) is across
    quad = PolyMesh.from_polygons(across.vertices, [[0, 1, 2, 3]])
    assert normal_flips(quad, pts, nrm) is quad  # quads are left alone


def test_snapping_with_normals_keeps_a_thin_part_two_sided() -> None:
    # a plate 0.02 thick, sampled on both sides: the 8 nearest points of a vertex lie on
    # both, so their plane is the mid-plane, inside the plate; the normals tell them apart
    g = np.linspace(-0.2, 0.2, 9)
    xy = np.array([[x, y] for x in g for y in g])
    top, bottom = np.c_[xy, np.full(len(xy), 0.01)], np.c_[xy, np.full(len(xy), -0.01)]
    pts = np.concatenate([top, bottom])
    nrm = np.concatenate([np.tile([0, 0, 1.0], (len(xy), 1)), np.tile([0, 0, -1.0], (len(xy), 1))])
    v = np.array([[0.02, 0.02, 0.006], [0.02, 0.02, -0.007]])
    assert np.abs(snap_to_points(v, pts)[:, 2]).max() < 0.002  # PCA: the mid-plane
    s = snap_to_points(v, pts, normals=nrm)
    assert np.allclose(s[:, 2], [0.01, -0.01]) and np.allclose(s[:, :2], v[:, :2])


def test_snap_keeps_a_vertex_within_reach_of_the_points_that_place_it() -> None:
    """Past the end of a strip of points, the plane alone would leave a vertex far off the
    surface; its offset along the plane is cut to the reach of its nearest points."""
    rng = np.random.default_rng(3)
    pts = np.c_[rng.uniform(-0.4, 0.0, 3000), rng.uniform(-0.1, 0.1, 3000), np.zeros(3000)]
    inside = np.array([[-0.2, 0.0, 0.05]])
    beyond = np.array([[0.3, 0.0, 0.05]])  # 0.3 past the strip's end at x = 0
    for normals in (None, np.tile([0.0, 0.0, 1.0], (len(pts), 1))):
        s_in = snap_to_points(inside, pts, 8, normals)
        assert np.allclose(s_in, [[-0.2, 0.0, 0.0]])  # a plain projection inside the strip
        s = snap_to_points(beyond, pts, 8, normals)
        assert abs(s[0, 2]) < 1e-9  # on the plane
        gap = np.linalg.norm(pts - s[0], axis=1).min()
        assert gap < 0.05, gap  # within a neighbourhood of the points, not 0.3 past them


def _annulus(n: int = 4000) -> np.ndarray:
    rng = np.random.default_rng(5)
    r, a = np.sqrt(rng.uniform(0.2**2, 0.45**2, n)), rng.uniform(0, 2 * np.pi, n)
    return np.c_[r * np.cos(a), r * np.sin(a), np.zeros(n)]


def test_point_support_tells_a_face_across_a_gap_from_one_on_the_surface() -> None:
    from lato2.topology.off_surface import PointSupport

    support = PointSupport(_annulus())
    v = np.array([[0.3, 0.0, 0], [0.35, 0.05, 0], [0.3, 0.05, 0],  # on the ring
                  [-0.15, -0.15, 0], [0.15, -0.15, 0], [0.0, 0.15, 0]])  # over the hole  # fmt: skip
    faces = [np.array([0, 1, 2]), np.array([3, 4, 5])]
    assert support.off(v, faces, 1.5).tolist() == [False, True]
    assert [f.tolist() for f in support.keep(v, faces, 1.5)] == [[0, 1, 2]]
    assert len(support.keep(v, faces, 0.0)) == 2  # 0: off
    lifted = v + [0, 0, 0.1]  # the same ring face, a tenth of the box above the points
    assert support.off(lifted, faces[:1], 1.5).tolist() == [True]


def test_close_surface_leaves_a_gap_of_the_condition_open() -> None:
    """A fan over the annulus's hole spans a gap of the condition: with ``off_surface`` the
    closing leaves it out (and fills nothing there), without it the fan stays."""
    pts = _annulus()
    ring = np.array([[np.cos(a), np.sin(a), 0.0] for a in np.linspace(0, 2 * np.pi, 9)[:-1]])
    v = np.r_[0.2 * ring, 0.45 * ring, [[0.0, 0.0, 0.0]]]
    quads = [[i, (i + 1) % 8, 8 + (i + 1) % 8, 8 + i] for i in range(8)]
    fan = [[16, (i + 1) % 8, i] for i in range(8)]  # over the hole, from a centre vertex
    mesh = PolyMesh.from_polygons(v, quads + fan)
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    cfg = _closing(open_rim_share=0.0)
    kept = close_surface(mesh, cfg, pts, nrm)
    assert {tuple(p) for p in kept.polygons()} >= {tuple(q) for q in quads}
    assert not any(16 in p for p in kept.polygons())  # the fan is gone, nothing refilled
    assert not any(len(set(p) & set(range(8))) == len(p) for p in kept.polygons())
    off = cfg.model_copy(update={"off_surface": 0.0})
    assert sum(16 in p for p in close_surface(mesh, off, pts, nrm).polygons()) == 8
