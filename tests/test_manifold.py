"""`make_edge_manifold` and `save_mesh`'s guarantee: what lato2 writes is edge-manifold, and a
mesh that already is one (the default pipeline's usual output) is written byte for byte as
before."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from badmeshes import CUBE_QUADS, CUBE_VERTS

from lato2.mesh.manifold import COUNT_KEYS, make_edge_manifold
from lato2.mesh.obj import format_obj, load_obj
from lato2.mesh.points import report_path, save_mesh
from lato2.mesh.polymesh import PolyMesh
from lato2.mesh.quality import quality_report

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
ZERO = dict.fromkeys(COUNT_KEYS, 0)


def fin() -> PolyMesh:
    """Two coplanar quads on edge 0-1 and a third quad standing up from that edge."""
    v = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [1, -1, 0], [0, -1, 0], [1, 0, 1], [0, 0, 1]]
    return PolyMesh.from_polygons(np.array(v, float), [[0, 1, 2, 3], [1, 0, 5, 4], [0, 1, 6, 7]])


def bow_tie() -> PolyMesh:
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]], float)
    return PolyMesh.from_polygons(v, [[0, 1, 2], [0, 3, 4]])


def max_faces_per_edge(mesh: PolyMesh) -> int:
    _, counts = np.unique(np.sort(mesh.half_edges(), axis=1), axis=0, return_counts=True)
    return int(counts.max())


def test_an_edge_of_three_faces_keeps_the_coplanar_pair() -> None:
    mesh = fin()
    assert max_faces_per_edge(mesh) == 3 and quality_report(mesh)["non_manifold_edges"] == 1
    out, counts = make_edge_manifold(mesh)
    assert max_faces_per_edge(out) == 2 and counts["removed_faces"] == 1
    assert [p.tolist() for p in out.polygons()] == [[0, 1, 2, 3], [1, 0, 5, 4]]  # the fin went
    np.testing.assert_array_equal(out.vertices, mesh.vertices)  # nothing moved or dropped
    again, counts2 = make_edge_manifold(mesh)  # deterministic
    assert counts2 == counts and np.array_equal(again.face_index, out.face_index)


def test_save_mesh_writes_a_manifold_mesh_and_its_report(tmp_path: Path) -> None:
    rep = save_mesh(tmp_path / "fin.obj", fin())
    back = load_obj(tmp_path / "fin.obj")
    assert max_faces_per_edge(back) == 2 and back.num_faces == 2
    on_disk = json.loads(report_path(tmp_path / "fin.obj").read_text())
    assert report_path(tmp_path / "fin.obj").name == "fin.obj.report.json"
    assert on_disk == rep and rep["non_manifold_edges"] == 0
    assert rep["repaired"]["removed_faces"] == 1
    save_mesh(tmp_path / "fin.ply", fin(), report=False)
    ply = trimesh.load(tmp_path / "fin.ply", process=False)
    assert len(ply.faces) == 4 and not report_path(tmp_path / "fin.ply").exists()


def test_a_bow_tie_vertex_is_split_per_fan() -> None:
    mesh = bow_tie()
    assert quality_report(mesh)["non_manifold_vertices"] == 1
    out, counts = make_edge_manifold(mesh)
    assert counts == {**ZERO, "split_vertices": 1}
    assert out.num_vertices == 6 and quality_report(out)["non_manifold_vertices"] == 0
    np.testing.assert_array_equal(out.vertices[:5], mesh.vertices)  # the input's indices hold
    np.testing.assert_array_equal(out.vertices[5], mesh.vertices[0])  # the copy, same place
    assert out.face_index.tolist() == [0, 1, 2, 5, 3, 4]  # the first fan keeps vertex 0


def test_two_cubes_on_one_edge_and_a_flipped_face() -> None:
    two = PolyMesh.from_polygons(
        np.concatenate([CUBE_VERTS, CUBE_VERTS + [0.0, 1.0, 1.0]]),
        CUBE_QUADS + [[i + 8 for i in q] for q in CUBE_QUADS],
    ).welded()
    out, counts = make_edge_manifold(two)
    assert max_faces_per_edge(out) == 2 and counts["removed_faces"] == 2
    r = quality_report(out)
    assert r["non_manifold_edges"] == r["non_manifold_vertices"] == r["misoriented_edges"] == 0
    cube = PolyMesh.from_polygons(CUBE_VERTS, [CUBE_QUADS[0][::-1], *CUBE_QUADS[1:]])
    out, counts = make_edge_manifold(cube)
    assert counts == {**ZERO, "flipped_faces": 1}
    assert out.polygons()[0].tolist() == [2, 0, 1, 3]  # the same cycle as CUBE_QUADS[0]
    assert quality_report(out)["misoriented_edges"] == 0


@pytest.mark.parametrize("name", ["cube", "oded_goathead", "oded_spot_control_mesh"])
def test_a_manifold_mesh_passes_through_unchanged(name: str, tmp_path: Path) -> None:
    if name == "cube":
        mesh = PolyMesh.from_polygons(CUBE_VERTS, CUBE_QUADS)
    else:
        mesh = load_obj(RAW / f"{name}.obj")
    out, counts = make_edge_manifold(mesh)
    assert out is mesh and counts == ZERO
    rep = save_mesh(tmp_path / "m.obj", mesh)  # the same bytes as before the repair existed
    assert (tmp_path / "m.obj").read_text() == format_obj(mesh) and rep["repaired"] == ZERO


def test_repeated_corners_are_collapsed_or_the_polygon_removed() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    mesh = PolyMesh.from_polygons(v, [[0, 1, 1, 2], [0, 2, 3, 2]])
    out, counts = make_edge_manifold(mesh)
    assert [p.tolist() for p in out.polygons()] == [[0, 1, 2]]
    assert counts == {**ZERO, "collapsed_corners": 1, "removed_faces": 1}


def moebius(n: int = 12) -> PolyMesh:
    """A band of ``n`` quads with a half twist: no orientation is consistent on it."""
    t = 2 * np.pi * np.arange(n) / n
    centre = np.stack([np.cos(t), np.sin(t), 0 * t], 1)
    across = np.stack([np.cos(t / 2) * np.cos(t), np.cos(t / 2) * np.sin(t), np.sin(t / 2)], 1)
    v = np.concatenate([centre - 0.2 * across, centre + 0.2 * across])  # 0..n-1 one rim
    quads = [[i, (i + 1), n + i + 1, n + i] for i in range(n - 1)]
    quads.append([n - 1, n, 0, 2 * n - 1])  # the twist: the last quad joins rim to rim
    return PolyMesh.from_polygons(v, quads)


def test_a_non_orientable_band_loses_one_face_and_is_oriented() -> None:
    band = moebius()
    assert quality_report(band)["misoriented_edges"] >= 1
    out, counts = make_edge_manifold(band)
    rep = quality_report(out)
    assert rep["misoriented_edges"] == 0 and rep["non_manifold_edges"] == 0
    assert counts["unorientable_faces"] == 1 and out.num_faces == band.num_faces - 1
    assert rep["components"] == 1  # a strip now, still in one piece
    # an orientable mesh with a flipped face loses nothing (rule 4 alone)
    cube = PolyMesh.from_polygons(CUBE_VERTS, [q[::-1] if k == 2 else q
                                              for k, q in enumerate(CUBE_QUADS)])  # fmt: skip
    out, counts = make_edge_manifold(cube)
    assert counts["unorientable_faces"] == 0 and out.num_faces == 6
