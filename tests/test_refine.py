"""The geometric refinement of a generation (`lato2.generate.refine`): farthest-point
thinning, snapping onto the condition's surface, closing short holes, and the paper's path
when they are switched off."""

from __future__ import annotations

import numpy as np

from lato2.config.generate import GenerateConfig
from lato2.generate.evaluate import boundary_edge_share
from lato2.generate.refine import close_surface, refine_vertices, snap_to_points, thin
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
    pts = np.c_[rng.uniform(-0.5, 0.5, (500, 2)), np.zeros(500)]  # the plane z = 0
    paper = GenerateConfig(vertex_oversample=1, snap=False)
    assert np.array_equal(refine_vertices(cand, 40, pts, paper, True), cand)
    full = GenerateConfig()
    r = refine_vertices(cand, 40, pts, full, True)
    assert r.shape == (40, 3) and np.abs(r[:, 2]).max() < 1e-12
    assert np.array_equal(r[:, :2], thin(cand, 40)[:, :2])
    # count control by the flow alone (no decoded count): nothing to thin, still snapped
    assert len(refine_vertices(cand, 40, pts, full, False)) == len(cand)
    # a slanted cloud in the cube's corner (x + z = 0.9, x and z up to 0.5): a vertex at
    # x = 0.5 below it projects to x = 0.55; the refined vertex stays in the cube (the
    # T-Flow rejects any other)
    x = rng.uniform(0.4, 0.5, 300)
    slant = np.c_[x, rng.uniform(-0.2, 0.2, 300), 0.9 - x]
    low = np.array([[0.5, 0.0, 0.3]])
    assert snap_to_points(low, slant)[0, 0] > 0.54
    assert refine_vertices(low, 1, slant, full, True).max() <= 0.5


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
    assert close_surface(cube, GenerateConfig(close_holes=False)) is cube
    assert close_surface(cube, GenerateConfig(max_hole_edges=3)) is cube  # loop of 4: left open


def test_close_surface_drops_generated_faces_that_cut_the_surface() -> None:
    from lato2.edit.quality import self_intersecting_faces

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
    kept = close_surface(pierced, GenerateConfig(drop_self_intersecting=False))
    assert any(p.max() >= 8 for p in kept.polygons())  # with the flag off, it stays
