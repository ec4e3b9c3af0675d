"""Open surfaces stay open: the condition's own boundary estimated from its points
(`lato2.topology.point_boundary`), and the closing after generation leaving the rims along it
open (`lato2.topology.repair` ``open_at``, `lato2.generate.refine.close_surface`)."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from lato2.config import Params
from lato2.config.close import CloseConfig
from lato2.config.generate import GenerateConfig
from lato2.generate.evaluate import boundary_edge_share
from lato2.generate.pipeline import finish_surface
from lato2.generate.refine import close_surface, sheet_rim
from lato2.mesh.polymesh import PolyMesh
from lato2.topology.close import boundary_loops, holes_only
from lato2.topology.fans import centre_fans
from lato2.topology.point_boundary import boundary_points, near_points
from lato2.topology.repair import repair


def _plane(n: int = 2048, seed: int = 0, noise: float = 0.003) -> np.ndarray:
    """``n`` random points of the square [-0.5, 0.5]^2 at z = 0 (+ normal noise)."""
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(-0.5, 0.5, (n, 2)), noise * rng.standard_normal(n)]


def _to_edge(p: np.ndarray) -> np.ndarray:
    return 0.5 - np.abs(p[:, :2]).max(1)


def _cylinder(n: int = 2048, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Points and outward normals of an uncapped cylinder of radius 0.3, z in [-0.5, 0.5]."""
    rng = np.random.default_rng(seed)
    th, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(-0.5, 0.5, n)
    return np.c_[0.3 * np.cos(th), 0.3 * np.sin(th), z], np.c_[np.cos(th), np.sin(th), 0 * z]


def _sphere(n: int = 2048, seed: int = 2) -> np.ndarray:
    s = np.random.default_rng(seed).standard_normal((n, 3))
    return 0.5 * s / np.linalg.norm(s, axis=1, keepdims=True)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_planes_boundary_is_found_along_its_edges_and_nowhere_inside(seed: int) -> None:
    p = _plane(seed=seed)
    for normals in (None, np.tile([0.0, 0.0, 1.0], (len(p), 1))):
        flag = boundary_points(p, normals)
        d = _to_edge(p)
        assert flag[d < 0.01].mean() > 0.85  # the rim: nearly every point on it
        assert not flag[d > 0.1].any()  # the inside (neighbourhood radius ~0.06): none
        assert flag.mean() < 0.12


def test_a_planes_boundary_holds_for_sparse_and_uneven_sampling() -> None:
    rng = np.random.default_rng(3)
    sparse = _plane(300, seed=3, noise=0.0)
    flag = boundary_points(sparse)
    assert flag[_to_edge(sparse) < 0.03].mean() > 0.8 and not flag[_to_edge(sparse) > 0.2].any()
    uneven = _plane(3000, seed=4)
    uneven[:, 0] = np.sqrt(rng.uniform(0, 1, len(uneven))) - 0.5  # density 0 -> 2 along x
    flag = boundary_points(uneven)
    assert flag[_to_edge(uneven) < 0.01].mean() > 0.75
    assert (flag & (_to_edge(uneven) > 0.15)).sum() <= 3  # the sparsest corner may slip one


def test_an_uncapped_cylinders_boundary_is_its_two_rims() -> None:
    p, n = _cylinder()
    for normals in (None, n):
        flag = boundary_points(p, normals)
        z = p[:, 2]
        assert not flag[np.abs(z) < 0.4].any()
        assert flag[np.abs(z) > 0.49].mean() > 0.8
        assert (flag & (z > 0)).sum() > 25 and (flag & (z < 0)).sum() > 25  # both rims


def test_a_closed_surface_has_no_boundary() -> None:
    s = _sphere()
    assert boundary_points(s, s).mean() <= 0.002 and boundary_points(s).mean() <= 0.002
    noisy = s * (1 + 0.01 * np.random.default_rng(5).standard_normal((len(s), 1)))
    assert boundary_points(noisy).mean() <= 0.002
    # a cube's edges and corners are creases, not rims
    rng = np.random.default_rng(6)
    c = rng.uniform(-0.5, 0.5, (6000, 3))
    axis = rng.integers(0, 3, len(c))
    c[np.arange(len(c)), axis] = np.where(rng.uniform(size=len(c)) < 0.5, -0.5, 0.5)
    assert boundary_points(c).mean() <= 0.002


def test_a_thin_closed_plate_is_no_sheet_with_its_normals() -> None:
    top = _plane(3000, seed=7, noise=0.0) + [0, 0, 0.01]
    bottom = top - [0, 0, 0.02]
    p = np.r_[top, bottom]
    n = np.r_[np.tile([0.0, 0, 1], (len(top), 1)), np.tile([0.0, 0, -1], (len(top), 1))]
    assert not boundary_points(p, n).any()  # both sides face apart: a closed part
    assert not boundary_points(p[:4]).any()  # too few points to tell


def test_near_points_and_holes_only() -> None:
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 2, 0]])
    assert near_points(v, np.array([[0.9, 0, 0]]), 0.2).tolist() == [False, True, False]
    assert not near_points(v, np.zeros((0, 3)), 1.0).any()
    loops = [np.array([0, 1, 2]), np.array([3, 4, 5, 6])]
    mask = np.array([True, True, False, True, False, False, False])
    assert len(holes_only(loops, None)) == 2 and len(holes_only(loops, mask, 0.0)) == 2
    (kept,) = holes_only(loops, mask, 0.5)  # 2 of 3 on the boundary: a rim; 1 of 4: a hole
    assert kept.tolist() == [3, 4, 5, 6]


def test_open_rim_share_is_validated() -> None:
    assert CloseConfig().open_rim_share == 0.5
    with pytest.raises(ValidationError):
        CloseConfig(open_rim_share=1.5)
    with pytest.raises(ValidationError):
        CloseConfig(open_rim_share=-0.1)


def _sheet(n: int = 12, hole: bool = True, seed: int = 0) -> tuple[np.ndarray, list[np.ndarray]]:
    """A generated-like open sheet: an ``n`` x ``n`` grid over [-0.45, 0.45]^2 at z = 0,
    jittered in the plane, split into triangles along alternating diagonals, with (``hole``)
    the two triangles of one quad near the middle and the four around one vertex missing:
    a 4-edge and an 8-edge interior hole."""
    rng = np.random.default_rng(seed)
    g = np.linspace(-0.45, 0.45, n)
    v = np.array([[x, y, 0.0] for y in g for x in g])
    v[:, :2] += rng.uniform(-0.15, 0.15, (len(v), 2)) * (g[1] - g[0])
    faces = []
    for r in range(n - 1):
        for c in range(n - 1):
            a, b, d, e = r * n + c, r * n + c + 1, (r + 1) * n + c, (r + 1) * n + c + 1
            if (r + c) % 2:
                faces += [np.array([a, b, e]), np.array([a, e, d])]
            else:
                faces += [np.array([a, b, d]), np.array([b, e, d])]
    if hole:
        drop_quad = {2 * ((n // 2) * (n - 1) + n // 2), 2 * ((n // 2) * (n - 1) + n // 2) + 1}
        centre = 3 * n + 4  # a vertex well inside, of degree 8: its fan of faces goes
        faces = [f for k, f in enumerate(faces) if k not in drop_quad and centre not in f.tolist()]
    return v, faces


def _edge_counts(faces: list[np.ndarray], n: int) -> np.ndarray:
    he = np.concatenate([np.c_[f, np.roll(f, -1)] for f in faces])
    _, counts = np.unique(he.min(1) * n + he.max(1), return_counts=True)
    return counts


def test_the_closing_leaves_a_sheets_rim_open_and_closes_its_holes() -> None:
    v, faces = _sheet()
    loops = boundary_loops(faces)
    assert sorted(len(lp) for lp in loops) == [4, 8, 44]  # two holes and the 44-edge rim
    rim = sheet_rim(v, faces, _plane(), None)
    assert rim is not None
    every = np.ones(len(v), bool)
    new, fill = repair(v, [], faces, every, None, CloseConfig(), open_at=rim)
    after = boundary_loops([*new, *fill])
    assert [len(lp) for lp in after] == [44]  # the rim stays open, both holes are closed
    assert _edge_counts([*new, *fill], len(v)).max() == 2
    # without the boundary (editing's call, or the knob off) the rim was capped: a
    # double-sided shell, every edge in two faces, over the sheet
    new, old_fill = repair(v, [], faces, every, None, CloseConfig())
    assert boundary_loops([*new, *old_fill]) == []
    new, off = repair(v, [], faces, every, None, CloseConfig(open_rim_share=0.0), open_at=rim)
    assert len(off) == len(old_fill)
    # the centre fans skip the rim too
    assert centre_fans(v, faces, every, 256, rim)[1] != []  # the holes get fans
    _, fans = centre_fans(v, [f for f in faces], every, 256, np.ones(len(v), bool))
    assert fans == []  # every loop on the boundary: no fan at all


def test_generations_closing_keeps_a_plane_an_open_sheet() -> None:
    v, faces = _sheet()
    mesh = PolyMesh.from_polygons(v, faces)
    pts = _plane()
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    for normals in (None, nrm):
        out = close_surface(mesh, GenerateConfig(), pts, normals)
        loops = boundary_loops(out.polygons())
        assert [len(lp) for lp in loops] == [44]  # open: its rim, and no hole
        assert _edge_counts(list(out.polygons()), out.num_vertices).max() == 2
        # one layer, not two: the faces cover the sheet's area once
        tris, _ = out.triangulate()
        x = out.vertices
        area = 0.5 * np.linalg.norm(
            np.cross(x[tris[:, 1]] - x[tris[:, 0]], x[tris[:, 2]] - x[tris[:, 0]]), axis=1
        )
        hull = (np.ptp(v[:, 0]) * np.ptp(v[:, 1])) * 1.01
        assert area.sum() < hull
    off = GenerateConfig(close=GenerateConfig().close.model_copy(update={"open_rim_share": 0.0}))
    assert boundary_loops(close_surface(mesh, off, pts, nrm).polygons()) == []  # the old shell
    # the end of every generation path (the closing, then the edge-manifold repair)
    out = finish_surface(mesh, Params(), pts.astype(np.float32), nrm.astype(np.float32))
    loops = boundary_loops(out.polygons())
    assert boundary_edge_share(out) > 0 and [len(lp) for lp in loops] == [44]


def _tube(rings: int = 10, n: int = 16) -> tuple[np.ndarray, list[np.ndarray]]:
    """An uncapped cylinder mesh (radius 0.3, z in [-0.45, 0.45]) with one quad missing."""
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    zs = np.linspace(-0.45, 0.45, rings)
    v = np.concatenate([np.c_[0.3 * np.cos(th), 0.3 * np.sin(th), np.full(n, z)] for z in zs])
    faces = [
        np.array([r * n + i, r * n + (i + 1) % n, (r + 1) * n + (i + 1) % n, (r + 1) * n + i])
        for r in range(rings - 1)
        for i in range(n)
        if (r, i) != (rings // 2, 3)
    ]
    return v, faces


def test_generations_closing_keeps_a_cylinders_rims_and_closes_its_hole() -> None:
    v, faces = _tube()
    mesh = PolyMesh.from_polygons(v, faces)
    pts, nrm = _cylinder()
    pts[:, 2] *= 0.9 / 1.0  # the points span the tube's z range, [-0.45, 0.45]
    out = close_surface(mesh, GenerateConfig(), pts, nrm)
    assert sorted(len(lp) for lp in boundary_loops(out.polygons())) == [16, 16]
    no_rim = GenerateConfig(close=GenerateConfig().close.model_copy(update={"open_rim_share": 0.0}))
    # the caps would span a gap of the points, so the gap rule alone keeps the rims open too
    assert len(boundary_loops(close_surface(mesh, no_rim, pts, nrm).polygons())) == 2
    off = no_rim.model_copy(update={"off_surface": 0.0})
    assert boundary_loops(close_surface(mesh, off, pts, nrm).polygons()) == []  # capped


def test_a_closed_conditions_holes_are_closed_as_before() -> None:
    # a sphere mesh (UV) with a hole, its points: no boundary, so the hole is closed
    from lato2.synth.primitives import uv_sphere

    sphere = uv_sphere(16, 8)
    v = sphere.vertices / np.ptp(sphere.vertices, axis=0).max()
    polys = [np.asarray(p, np.int64) for p in sphere.polygons()]
    holed = PolyMesh.from_polygons(v, polys[:20] + polys[22:])
    pts = _sphere()
    assert sheet_rim(holed.vertices, polys, pts, pts) is None
    out = close_surface(holed, GenerateConfig(), pts, pts)
    assert boundary_loops(out.polygons()) == []
