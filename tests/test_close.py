"""Hole closing after the T-Flow, for editing and generation alike (`lato2.topology.close`,
`fill`, `repair`, `fans`)."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from lato2.config.close import CloseConfig
from lato2.topology.close import boundary_loops, close_holes, fill_loop


def _rules(**update: object) -> CloseConfig:
    """The closing rules of these tests: no regrow unless asked (no parts, so `bridge` and
    `refill_plain` do nothing)."""
    return CloseConfig(**{"regrow_rounds": 0, **update})


def _tube(rings: int, n: int = 12, skip: tuple[int, ...] = ()) -> tuple[np.ndarray, list]:
    """A cylinder of ``rings`` rings of ``n`` vertices; quads between rings r and r+1 unless
    r is in ``skip`` (a gap)."""
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    v = np.concatenate([np.c_[np.cos(th), np.sin(th), np.full(n, z)] for z in range(rings)])
    faces = []
    for r in range(rings - 1):
        if r in skip:
            continue
        for i in range(n):
            a, b = r * n + i, r * n + (i + 1) % n
            faces.append(np.array([a, b, b + n, a + n]))
    return v, faces


def _edge_uses(faces: list) -> Counter:
    c: Counter = Counter()
    for f in faces:
        for a, b in zip(f, np.roll(f, -1), strict=True):
            c[(min(a, b), max(a, b))] += 1
    return c


def test_boundary_loops_of_a_tube_are_its_two_rims() -> None:
    v, faces = _tube(3)
    loops = boundary_loops(faces)
    assert sorted(len(lp) for lp in loops) == [12, 12]
    assert {frozenset(lp.tolist()) for lp in loops} == {
        frozenset(range(12)),
        frozenset(range(24, 36)),
    }


def test_fill_loop_square_winds_against_the_loop() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    loop = np.array([0, 1, 2, 3])  # counter-clockwise seen from +z
    tris = fill_loop(v, loop)
    assert len(tris) == 2
    for t in tris:
        n = np.cross(v[t[1]] - v[t[0]], v[t[2]] - v[t[0]])
        assert n[2] < 0  # the fill faces the other way, as a face sharing the loop's edges would
    area = sum(0.5 * np.linalg.norm(np.cross(v[t[1]] - v[t[0]], v[t[2]] - v[t[0]])) for t in tris)
    assert np.isclose(area, 1.0)


def test_close_holes_bridges_two_parts_into_a_band() -> None:
    v, faces = _tube(4, skip=(1,))  # rings 0-1 and 2-3, nothing between rings 1 and 2
    parts = np.repeat([0, 0, 1, 1], 12)
    region = np.zeros(len(v), bool)
    region[12:36] = True
    new = close_holes(v, faces, region, parts)
    new = [t for tris in new for t in tris]
    out = faces + new
    uses = _edge_uses(out)
    assert max(uses.values()) == 2  # manifold: no edge in a third face
    rims = sorted(len(lp) for lp in boundary_loops(out))
    assert rims == [12, 12]  # only the tube's two outer rims stay open
    # every new face spans the gap: one corner on ring 1, one on ring 2
    for t in new:
        assert parts[t].min() == 0 and parts[t].max() == 1


def test_close_holes_leaves_loops_away_from_the_region_and_long_loops() -> None:
    v, faces = _tube(3)
    region = np.zeros(len(v), bool)
    assert close_holes(v, faces, region) == []  # no loop touches the region
    region[:12] = True
    (rim,) = close_holes(v, faces, region)
    assert len(rim) == 10  # the first rim: a 12-gon, 10 triangles
    assert close_holes(v, faces, region, max_loop=11) == []


def test_close_holes_fills_a_missing_face() -> None:
    v, faces = _tube(4)
    missing = faces.pop(12 + 5)  # a quad of the middle band, away from the rims
    region = np.zeros(len(v), bool)
    region[missing] = True
    (new,) = close_holes(v, faces, region)
    assert len(new) == 1  # among quads, the missing face comes back as one quad
    assert sorted(new[0].tolist()) == sorted(missing.tolist())
    assert max(_edge_uses(faces + new).values()) == 2
    (tris,) = close_holes(v, faces, region, quads=False)  # or as two triangles
    assert len(tris) == 2 and set(np.concatenate(tris).tolist()) == set(missing.tolist())


def test_a_four_edge_hole_among_triangles_gets_two_triangles() -> None:
    v, faces = _tube(4)
    tri = []
    for f in faces:  # the tube's quads split into triangles, but one left out whole
        tri += [f[[0, 1, 2]], f[[0, 2, 3]]]
    missing = tri.pop(2 * 17 + 1), tri.pop(2 * 17)
    region = np.zeros(len(v), bool)
    region[np.concatenate(missing)] = True
    (new,) = close_holes(v, tri, region)
    assert len(new) == 2 and all(len(t) == 3 for t in new)


def _frame_with_hole(pierce_at: float) -> tuple[np.ndarray, list, np.ndarray]:
    """A 3x3 grid of quads without its centre, and a triangle through the plane at x, y =
    ``pierce_at`` (inside the hole at 1.5)."""
    g = np.array([[x, y, 0.0] for y in range(4) for x in range(4)])
    faces = [
        np.array([4 * y + x, 4 * y + x + 1, 4 * y + x + 5, 4 * y + x + 4])
        for y in range(3)
        for x in range(3)
        if (x, y) != (1, 1)
    ]
    c = pierce_at
    spike = np.array([[c, c, -1.0], [c + 0.1, c, 1.0], [c, c + 0.1, 1.0]])
    v = np.concatenate([g, spike])
    faces.append(np.array([16, 17, 18]))
    region = np.zeros(len(v), bool)
    region[[5, 6, 9, 10]] = True
    return v, faces, region


def test_a_fill_that_would_cut_through_a_face_is_refused() -> None:
    from lato2.topology.fill import clean_fills

    v, faces, region = _frame_with_hole(1.5)  # the spike goes through the hole
    loops = close_holes(v, faces, region)
    assert [len(t) for t in loops] == [1]  # the missing quad
    assert clean_fills(v, faces, loops) == []
    assert clean_fills(v, faces, loops, "triangle") == []
    v, faces, region = _frame_with_hole(10.0)  # the spike is far away
    loops = close_holes(v, faces, region)
    assert len(clean_fills(v, faces, loops)) == 1


def test_boundary_loops_survive_faces_wound_against_their_neighbours() -> None:
    # a generated mesh is not wound consistently everywhere; a walk along half-edges stops
    # where two neighbours disagree, so the rims must be found along undirected edges
    v, faces = _tube(3)
    faces[0] = faces[0][::-1].copy()  # a rim face wound against the others
    faces[13] = faces[13][::-1].copy()  # and one at the other rim
    loops = boundary_loops(faces)
    assert {frozenset(lp.tolist()) for lp in loops} == {
        frozenset(range(12)),
        frozenset(range(24, 36)),
    }
    for lp in loops:  # each walked as most of its edges' faces wind them: 11 of 12 agree
        he = {(a, b) for f in faces for a, b in zip(f, np.roll(f, -1), strict=True)}
        agree = sum((a, b) in he for a, b in zip(lp, np.roll(lp, -1), strict=True))
        assert agree == 11


def test_boundary_loops_split_where_two_holes_touch() -> None:
    # two triangles that meet at vertex 0 only: their boundary is a figure eight, which
    # comes out as two simple loops
    faces = [np.array([0, 1, 2]), np.array([0, 3, 4])]
    loops = boundary_loops(faces)
    assert sorted(sorted(lp.tolist()) for lp in loops) == [[0, 1, 2], [0, 3, 4]]
    assert all(len(set(lp.tolist())) == len(lp) for lp in loops)  # simple loops


def test_fill_loop_never_reuses_an_edge_of_the_mesh() -> None:
    # a bent quad: whichever diagonal the minimum-area fill takes, once that pair is an edge
    # of the mesh already the fill must take the other one
    v = np.array([[0, 0, 0], [1, 0, 0.5], [2, 0, 0], [1, 1, 0]], float)
    loop = np.array([0, 1, 2, 3])
    free = fill_loop(v, loop)
    diag = {
        tuple(sorted(set(t.tolist()) & set(u.tolist()))) for t in free for u in free if t is not u
    }
    (used,) = diag
    other = (1, 3) if used == (0, 2) else (0, 2)
    taken = np.array([used[0] * len(v) + used[1]], np.int64)
    tris = fill_loop(v, loop, taken=taken)
    assert len(tris) == 2
    shared = set(tris[0].tolist()) & set(tris[1].tolist())
    assert tuple(sorted(shared)) == other


def _slot_with_spike(spike_x: float) -> tuple[np.ndarray, list, np.ndarray]:
    """A 5x3 grid of quads without the three middle quads (a slot, an 8-edge hole), and a
    thin triangle through the plane at (``spike_x``, 1.5)."""
    g = np.array([[x, y, 0.0] for y in range(4) for x in range(6)])
    faces = [
        np.array([6 * y + x, 6 * y + x + 1, 6 * y + x + 7, 6 * y + x + 6])
        for y in range(3)
        for x in range(5)
        if not (y == 1 and 1 <= x <= 3)
    ]
    c = spike_x
    spike = np.array([[c, 1.45, -1.0], [c + 0.1, 1.45, 1.0], [c, 1.55, 1.0]])
    faces.append(np.array([24, 25, 26]))
    region = np.zeros(24 + 3, bool)
    region[[7, 8, 9, 10, 13, 14, 15, 16]] = True
    return np.concatenate([g, spike]), faces, region


def test_triangle_unit_keeps_the_part_of_a_fill_that_cuts_nothing() -> None:
    from lato2.edit.quality import boundary_edges
    from lato2.mesh.intersect import self_intersecting_faces
    from lato2.mesh.polymesh import PolyMesh
    from lato2.topology.fill import clean_fills

    v, faces, region = _slot_with_spike(1.2)  # the spike pierces the slot's left end
    loops = close_holes(v, faces, region)
    assert [len(t) for t in loops] == [6]
    assert clean_fills(v, faces, loops, "loop") == []  # the whole fill or nothing: nothing
    kept = clean_fills(v, faces, loops, "triangle")
    assert 0 < len(kept) < 6
    before, after = PolyMesh.from_polygons(v, faces), PolyMesh.from_polygons(v, faces + kept)
    assert self_intersecting_faces(after) == self_intersecting_faces(before)
    assert len(boundary_edges(after)) < len(boundary_edges(before))
    assert max(_edge_uses(faces + kept).values()) == 2
    v, faces, region = _slot_with_spike(20.0)  # far away: both units fill the whole slot
    loops = close_holes(v, faces, region)
    assert len(clean_fills(v, faces, loops, "triangle")) == len(clean_fills(v, faces, loops)) == 6


def test_prune_fills_drops_a_triangle_that_would_add_boundary() -> None:
    from lato2.topology.fill import clean_fills, prune_fills

    v, faces, _ = _slot_with_spike(20.0)
    air = np.array([[0.0, 0.0, 5.0], [1.0, 0.0, 5.0], [0.0, 1.0, 5.0]])
    v = np.concatenate([v, air])
    floating = np.array([0, 27, 28])  # touches the mesh at one vertex, two free edges
    assert prune_fills(v, faces, [floating]) == []
    assert prune_fills(v, [], [floating]) == []  # nothing to attach to
    with pytest.raises(ValueError, match="fill unit"):
        clean_fills(v, faces, [[floating]], "face")


def test_repair_drops_crossing_new_faces_but_never_kept_ones() -> None:
    from lato2.topology.repair import repair

    v, faces, region = _slot_with_spike(4.5)  # the spike pierces the quad at x 4-5, y 1-2
    grid, spike = faces[:-1], faces[-1]
    # the spike generated: it is dropped; the slot (away from it) is filled whole
    new, fill = repair(v, grid, [spike], region, None, _rules())
    assert new == [] and len(fill) == 6
    new, fill = repair(v, grid, [spike], region, None, _rules(drop_self_intersecting=False))
    assert len(new) == 1 and len(fill) == 6
    # the spike kept and the quad it cuts generated: the quad goes, the spike stays
    quad = next(k for k, f in enumerate(grid) if sorted(f.tolist()) == [10, 11, 16, 17])
    kept = [f for k, f in enumerate(grid) if k != quad] + [spike]
    new, _ = repair(v, kept, [grid[quad]], region, None, _rules())
    assert new == []


def _slot_with_flap() -> tuple[np.ndarray, list, np.ndarray, np.ndarray]:
    """The slot of `_slot_with_spike`, and a generated flap hung from its rim vertex 7 that
    crosses the slot's plane inside the slot: it cuts no face, but every fill of the slot
    would cut it."""
    v, faces, _ = _slot_with_spike(20.0)
    v = np.concatenate([v[:24], [[2.5, 1.5, -0.5], [2.6, 1.6, 0.5]]])
    region = np.zeros(26, bool)
    region[[7, 8, 9, 10, 13, 14, 15, 16]] = True
    return v, faces[:-1], np.array([7, 24, 25]), region


def test_regrow_drops_the_flap_that_blocks_a_fill_and_closes_the_hole() -> None:
    from lato2.edit.quality import boundary_edges
    from lato2.mesh.intersect import self_intersecting_faces
    from lato2.mesh.polymesh import PolyMesh
    from lato2.topology.repair import repair

    v, grid, flap, region = _slot_with_flap()
    assert self_intersecting_faces(PolyMesh.from_polygons(v, [*grid, flap])) == 0
    rim = len(boundary_edges(PolyMesh.from_polygons(v, grid)))  # outer rim + the slot
    new, fill = repair(v, grid, [flap], region, None, _rules())  # no regrow: the slot stays open
    assert len(new) == 1 and 0 < len(fill) < 6
    new, fill = repair(v, grid, [flap], region, None, _rules(regrow_rounds=1))
    assert new == [] and len(fill) == 6  # the flap went, the slot is closed whole
    closed = PolyMesh.from_polygons(v, [*grid, *fill])
    assert self_intersecting_faces(closed) == 0
    assert len(boundary_edges(closed)) == rim - 8  # only the grid's outer rim is left
    # a kept flap is never dropped: the fill makes do around it
    new, fill = repair(v, [*grid, flap], [], region, None, _rules(regrow_rounds=2))
    assert new == [] and len(fill) < 6


def test_attached_drops_regenerated_patches_that_touch_no_input() -> None:
    from lato2.edit.merge import attached

    kept = [np.array([0, 1, 2, 3])]
    near = np.array([2, 3, 4])  # shares an edge with the kept quad
    chain = np.array([4, 5, 6])  # touches the kept quad only through `near`
    far = np.array([7, 8, 9])  # a floating patch
    assert attached(10, kept, [near, chain, far]).tolist() == [True, True, False]
    assert attached(10, kept, []).tolist() == []
    assert attached(10, [], [far]).tolist() == [True]  # no anchor at all


def _saddle_hole(h: float = 0.4) -> tuple[np.ndarray, list, np.ndarray]:
    """A 4-edge hole a b c d on a saddle (a, c at z = 0; b, d at z = h) in a ring of
    triangles with an 8-edge outer rim, and a closed tetrahedron on each of the hole's
    diagonals (a-c below, b-d above). Both diagonals are then edges of the mesh, so no
    triangulation of the hole from its own corners is allowed; a fan from its centroid
    touches the tetrahedra only at a, b, c, d. The ring is of triangles, so that the hole
    is no missing quad (`close_holes`'s quad rule)."""
    inner = np.array([[1, 0, 0], [0, 1, h], [-1, 0, 0], [0, -1, h]], float)
    corner = 2 * inner * [1, 1, 0.5]
    mid = 0.6 * (corner + np.roll(corner, -1, axis=0)) * [1, 1, 1 / 1.2]
    outer = np.stack([corner, mid], 1).reshape(8, 3)  # 4 + 2i: corner i, 5 + 2i: midpoint
    below = [[0.0, 0.3, -2.0], [0.0, -0.3, -2.0]]  # tetra on a(0)-c(2): apices 12, 13
    above = [[0.3, 0.0, h + 2.0], [-0.3, 0.0, h + 2.0]]  # tetra on b(1)-d(3): apices 14, 15
    v = np.concatenate([inner, outer, below, above])
    ring = []
    for i in range(4):
        j, oi, om, oj = (i + 1) % 4, 4 + 2 * i, 5 + 2 * i, 4 + (2 * i + 2) % 8
        ring += [[i, oi, om], [i, om, j], [j, om, oj]]
    tet_ac = [[0, 2, 12], [2, 0, 13], [0, 12, 13], [2, 13, 12]]
    tet_bd = [[1, 3, 14], [3, 1, 15], [1, 14, 15], [3, 15, 14]]
    faces = [np.array(f) for f in ring + tet_ac + tet_bd]
    region = np.zeros(len(v), bool)
    region[:4] = True
    return v, faces, region


def test_centre_fans_close_a_hole_that_no_diagonal_can() -> None:
    from lato2.edit.quality import boundary_edges
    from lato2.mesh.intersect import self_intersecting_faces
    from lato2.mesh.polymesh import PolyMesh
    from lato2.topology.close import edge_keys
    from lato2.topology.fans import centre_fans
    from lato2.topology.repair import repair

    v, faces, region = _saddle_hole()
    assert self_intersecting_faces(PolyMesh.from_polygons(v, faces)) == 0
    hole = next(lp for lp in boundary_loops(faces) if set(lp.tolist()) == {0, 1, 2, 3})
    assert fill_loop(v, hole, None, edge_keys(faces, len(v))) == []  # both diagonals taken
    new, fill = repair(v, faces, [], region, None, _rules(regrow_rounds=2))
    assert fill == []  # the closing leaves it open
    extra, fans = centre_fans(v, faces, region, 256)
    assert extra.shape == (1, 3) and np.allclose(extra[0], v[:4].mean(0))
    assert len(fans) == 4 and all(16 in t for t in fans)  # the new vertex is numbered 16
    closed = PolyMesh.from_polygons(np.r_[v, extra], [*faces, *fans])
    assert self_intersecting_faces(closed) == 0
    before = len(boundary_edges(PolyMesh.from_polygons(v, faces)))
    assert len(boundary_edges(closed)) == before - 4  # the hole's four edges are closed
    assert all(16 not in e for e in boundary_edges(closed).tolist())
    # wound against the loop: every directed edge of the closed hole is used once
    he = closed.half_edges()
    assert len({tuple(e) for e in he.tolist()}) == len(he)
    # outside the region, or a loop of 3: left alone
    assert centre_fans(v, faces, np.zeros(len(v), bool), 256)[1] == []
    assert centre_fans(v, faces, region, 3)[1] == []


def test_centre_fans_refuse_a_fan_that_cuts_a_face() -> None:
    from lato2.topology.fans import centre_fans

    v, faces, region = _saddle_hole()
    # a spike standing through the hole's centre, from below to above
    v = np.concatenate([v, [[0.1, 0.05, -1.0], [-0.1, -0.05, -1.0], [0.0, 0.0, 1.5]]])
    faces = [*faces, np.array([16, 17, 18])]
    extra, fans = centre_fans(v, faces, np.r_[region, np.zeros(3, bool)], 256)
    assert len(extra) == 0 and fans == []


def test_close_surface_fans_the_holes_that_its_closing_leaves() -> None:
    from lato2.config.generate import GenerateConfig
    from lato2.generate.refine import close_surface
    from lato2.mesh.polymesh import PolyMesh

    v, faces, _ = _saddle_hole()
    mesh = PolyMesh.from_polygons(v, faces)
    close = GenerateConfig().close.model_copy(update={"max_hole_edges": 4})
    cfg = GenerateConfig(close=close)  # the hole; the 8-edge outer rim stays open
    closed = close_surface(mesh, cfg)
    assert closed.num_vertices == mesh.num_vertices + 1
    assert {len(lp) for lp in boundary_loops(closed.polygons())} == {8}
    assert np.array_equal(closed.vertices[: len(v)], v)  # the given vertices stay as they are
    no_fans = GenerateConfig(close=close.model_copy(update={"centre_fill": False}))
    off = close_surface(mesh, no_fans)
    assert off.num_vertices == mesh.num_vertices
    assert sorted(len(lp) for lp in boundary_loops(off.polygons())) == [4, 8]
