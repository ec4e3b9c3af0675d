"""Stitching's rules for real inputs (`lato2.edit.region`, `lato2.edit.merge`): repeated
faces, facing rims, the faces that hold an input's pieces together, and putting dropped
faces back. Pure geometry: no model."""

from __future__ import annotations

import numpy as np
from test_close import _tube

from lato2.edit.merge import reattach
from lato2.edit.quality import vertex_components
from lato2.edit.region import facing_rims, hold_together
from lato2.mesh.polymesh import PolyMesh


def _strip(n: int, y0: float = 0.0) -> PolyMesh:
    """``n`` unit quads in a row along x (vertices 2i at y0, 2i+1 at y0 + 1)."""
    v = np.array([[i, y0 + j, 0.0] for i in range(n + 1) for j in (0, 1)])
    quads = [[2 * i, 2 * i + 2, 2 * i + 3, 2 * i + 1] for i in range(n)]
    return PolyMesh.from_polygons(v, quads)


def test_without_repeated_faces_drops_copies_in_any_winding() -> None:
    base = _strip(3)
    polys = base.polygons()
    doubled = PolyMesh.from_polygons(base.vertices, [*polys, polys[1][::-1], np.roll(polys[2], 1)])
    out, dropped = doubled.without_repeated_faces()
    assert dropped == 2
    assert [p.tolist() for p in out.polygons()] == [p.tolist() for p in polys]
    same, none = base.without_repeated_faces()
    assert same is base and none == 0


def test_a_double_sided_sheets_rim_reads_as_open_once_the_copy_goes() -> None:
    base = _strip(3)
    doubled = PolyMesh.from_polygons(
        base.vertices, [*base.polygons(), *(p[::-1] for p in base.polygons())]
    )
    from lato2.edit.quality import boundary_edges

    assert len(boundary_edges(doubled)) == 0  # every rim edge has two faces
    assert len(boundary_edges(doubled.without_repeated_faces()[0])) == 8


def _two_tubes(gap: float) -> tuple[np.ndarray, list, np.ndarray]:
    """Two open tubes of radius 1 along z: A over z 0..2, B over z 2+gap..4+gap."""
    va, fa = _tube(3)
    vb = va + [0.0, 0.0, 2.0 + gap]
    polys = [*fa, *(f + len(va) for f in fa)]
    return np.concatenate([va, vb]), polys, np.repeat([0, 1], len(va))


def test_facing_rims_are_the_rims_that_face_each_other() -> None:
    v, polys, part = _two_tubes(0.4)  # rims 0.4 apart, each 2 across: facing at 0.25
    rims = facing_rims(v, polys, part, 0.25)
    z = v[:, 2]
    assert np.array_equal(rims, np.isclose(z, 2.0) | np.isclose(z, 2.4))  # not the far rims
    assert not facing_rims(v, polys, part, 0.1).any()  # 0.4 > 0.1 x 2
    assert not facing_rims(v, polys, part, 0.0).any()  # off
    far_v, far_polys, far_part = _two_tubes(3.0)
    assert not facing_rims(far_v, far_polys, far_part, 0.25).any()


def test_facing_rims_ignore_rims_of_the_same_input() -> None:
    v, polys = _tube(4, skip=(1,))  # one input with a gap: two rims that face each other
    assert not facing_rims(v, polys, np.zeros(len(v), int), 1.0).any()


def test_hold_together_keeps_the_strip_that_alone_joins_two_ends() -> None:
    mesh = _strip(10)
    drop = np.zeros(10, bool)
    drop[4:7] = True  # the middle: the two ends fall apart
    assert not hold_together(mesh, drop).any()
    drop = np.zeros(10, bool)
    drop[7:] = True  # one end: nothing falls apart
    assert np.array_equal(hold_together(mesh, drop), drop)


def test_hold_together_never_joins_two_separate_inputs() -> None:
    a, b = _strip(4), _strip(4, y0=5.0)
    polys = [*a.polygons(), *(p + a.num_vertices for p in b.polygons())]
    union = PolyMesh.from_polygons(np.concatenate([a.vertices, b.vertices]), polys)
    drop = np.zeros(8, bool)
    drop[[1, 2, 7]] = True  # a's middle two, b's last: a falls apart, b does not
    held = hold_together(union, drop)
    assert held.tolist() == [False] * 7 + [True]  # a held, b's end still goes, a-b never
    drop[5] = True  # b's second too: now b falls apart as well, and is held on its own
    assert hold_together(union, drop).tolist() == [False] * 7 + [True]


def test_reattach_puts_back_the_faces_that_rejoin_and_fit() -> None:
    mesh = _strip(5)
    polys = mesh.polygons()
    faces = [polys[0], polys[1], polys[3], polys[4]]  # quad 2 missing: two pieces
    spare = [polys[2]]
    back = reattach(mesh.vertices, faces, spare, join_only=True)
    assert [p.tolist() for p in back] == [polys[2].tolist()]
    lab = vertex_components(PolyMesh.from_polygons(mesh.vertices, [*faces, *back]))
    assert len(np.unique(lab)) == 1
    # a face that fits but joins nothing goes back only when join_only is off
    whole = [polys[0], polys[1], polys[2], polys[3]]
    assert reattach(mesh.vertices, whole, [polys[4]], join_only=True) == []
    assert len(reattach(mesh.vertices, whole, [polys[4]], join_only=False)) == 1


def test_reattach_refuses_a_face_whose_edge_has_two_faces() -> None:
    mesh = _strip(3)
    polys = mesh.polygons()
    # two faces over quad 1's edge 2-3 already: quad 1 would put it in a third
    flap = np.array([2, 3, len(mesh.vertices)])
    v = np.r_[mesh.vertices, [[1.0, 0.5, 1.0]]]
    faces = [polys[0], flap, polys[2]]
    assert reattach(v, faces, [polys[1]], join_only=True) == []


def test_edits_png_is_a_deterministic_png() -> None:
    from lato2.edit.merge import Edit
    from lato2.edit.plot import edits_png

    mesh = _strip(3)
    new = np.array([False, True, False])
    edit = Edit(mesh, new, np.zeros(mesh.num_vertices, bool), np.zeros(3, bool))
    png = edits_png([("a", edit), ("b", edit), ("c", edit)])
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and png == edits_png(
        [("a", edit), ("b", edit), ("c", edit)]
    )
    assert edits_png([])[:8] == b"\x89PNG\r\n\x1a\n"


def test_welded_in_order_merges_split_vertices_and_keeps_the_order() -> None:
    base = _strip(2)  # 6 vertices, 2 quads sharing the edge 2-3
    polys = base.polygons()
    split = np.r_[base.vertices, base.vertices[[2, 3]]]  # the second quad gets copies
    soup = PolyMesh.from_polygons(split, [polys[0], np.array([6, 4, 5, 7])])
    out, inv = soup.welded_in_order()
    assert np.array_equal(out.vertices, base.vertices)  # first occurrences, in order
    assert inv.tolist() == [0, 1, 2, 3, 4, 5, 2, 3]
    assert [p.tolist() for p in out.polygons()] == [p.tolist() for p in polys]
    same, ident = base.welded_in_order()
    assert same is base and ident.tolist() == list(range(6))


def _octahedron() -> tuple[np.ndarray, list[np.ndarray]]:
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    tris = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]
    return 0.4 * v, [np.array(t) for t in tris]


def test_refill_closes_the_holes_seam_manifold_opened_and_winds_them_as_their_neighbours() -> None:
    from lato2.config.close import CloseConfig
    from lato2.edit.merge import refill_manifold
    from lato2.mesh.quality import quality_report

    v, tris = _octahedron()
    faces = tris[:3] + tris[4:]  # one triangle dropped: a 3-edge hole
    region = np.ones(len(v), bool)
    out = refill_manifold(v, faces, region, CloseConfig())
    assert len(out) == 1 and set(out[0].tolist()) == set(tris[3].tolist())
    rep = quality_report(PolyMesh.from_polygons(v, [*faces, *out]))
    assert rep["boundary_edge_share"] == 0 and rep["misoriented_edges"] == 0
    assert rep["non_manifold_edges"] == 0
    # a hole away from the region is left alone
    far = np.zeros(len(v), bool)
    far[5] = True  # the dropped face's corners are 3, 0 and 4
    assert refill_manifold(v, faces, far, CloseConfig()) == []
    # nothing to fill: nothing added
    assert refill_manifold(v, tris, region, CloseConfig()) == []
