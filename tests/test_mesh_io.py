"""Loaders keep authored polygons (OBJ/OFF/PLY) and flatten triangle scenes (GLB/glTF/STL)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from lato2.mesh.io import load_mesh, parse_off, parse_ply
from lato2.mesh.obj import MeshFormatError
from lato2.mesh.polymesh import PolyMesh
from tests.badmeshes import CUBE_QUADS, CUBE_VERTS, ascii_ply_cube, cube_obj, cut_cube_obj

PENTA = [[0, 1, 2, 3, 4]]


def _ply_header(fmt: str, nv: int, nf: int, count_type: str = "uchar") -> bytes:
    return (
        f"ply\nformat {fmt} 1.0\ncomment test\nelement vertex {nv}\n"
        "property float x\nproperty float y\nproperty float z\nproperty float nx\n"
        f"element face {nf}\nproperty list {count_type} int vertex_indices\n"
        "property uchar red\nend_header\n"
    ).encode()


def _binary_ply(order: str, polys: list[list[int]]) -> bytes:
    body = b"".join(np.array([*v, 0.0], f"{order}f4").tobytes() for v in CUBE_VERTS.tolist())
    for p in polys:
        body += np.array([len(p)], "u1").tobytes() + np.array(p, f"{order}i4").tobytes()
        body += b"\x07"  # the per-face colour property after the list
    fmt = "binary_little_endian" if order == "<" else "binary_big_endian"
    return _ply_header(fmt, len(CUBE_VERTS), len(polys)) + body


def test_obj_quads_ngons_negative_indices(tmp_path: Path) -> None:
    text = (
        "# comment\nmtllib x.mtl\no part\n"
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 1.5 0\nvt 0 0\nvn 0 0 1\n"
        "f 1/1/1 2/1/1 3/1/1 4/1/1\n"  # quad with vt/vn
        "f -5 -4 -3 -1 -2\n"  # pentagon by negative (relative) indices
        "f 1 2 3\n"
    )
    (tmp_path / "m.obj").write_text(text)
    m = load_mesh(tmp_path / "m.obj")
    assert m.num_vertices == 5
    assert m.face_size.tolist() == [4, 5, 3]
    assert [p.tolist() for p in m.polygons()] == [[0, 1, 2, 3], [0, 1, 2, 4, 3], [0, 1, 2]]
    assert m.counts() == {"num_tri": 1, "num_quad": 1, "num_ngon": 1}


def test_obj_record_that_would_lose_data_is_an_error_naming_the_line(tmp_path: Path) -> None:
    assert load_mesh_text(tmp_path, cube_obj()).num_faces == 6
    # cut off inside the last line: dropping "f 2 6" would leave a cube with a hole, as ok
    with pytest.raises(MeshFormatError, match=r"^line 14: face has 2 vertex indices"):
        load_mesh_text(tmp_path, cut_cube_obj())
    lines = cube_obj().splitlines()
    for bad, lineno in (("f", 10), ("f 1", 12), ("v 1 2", 3), ("f 1 2 0", 9), ("f 1 2 99", 11)):
        text = "\n".join(lines[: lineno - 1] + [bad] + lines[lineno:]) + "\n"
        with pytest.raises(MeshFormatError, match=rf"^line {lineno}: "):
            load_mesh_text(tmp_path, text)


def load_mesh_text(folder: Path, text: str) -> PolyMesh:
    (folder / "m.obj").write_text(text)
    return load_mesh(folder / "m.obj")


def test_off_short_records_are_errors_naming_the_line() -> None:
    head, tri = "OFF\n# c\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n", "3 0 1 2\n"
    assert parse_off(f"{head}{tri}{tri}".encode()).num_faces == 2
    with pytest.raises(MeshFormatError, match=r"OFF line 8: face has 2 vertex indices"):
        parse_off(f"{head}{tri}2 0 1\n".encode())
    with pytest.raises(MeshFormatError, match=r"OFF line 8: face declares 3 indices but has 2"):
        parse_off(f"{head}{tri}3 0 1\n".encode())  # cut off inside the last line
    with pytest.raises(MeshFormatError, match=r"OFF line 5: vertex needs 3 coordinates"):
        parse_off(f"{head.replace('1 0 0', '1 0')}{tri}{tri}".encode())
    with pytest.raises(MeshFormatError, match=r"truncated: the header declares 3 vertices"):
        parse_off(f"{head}{tri}".encode())  # the second face is missing


def test_ply_short_or_cut_faces_are_errors() -> None:
    assert [p.tolist() for p in parse_ply(ascii_ply_cube(CUBE_QUADS)).polygons()] == CUBE_QUADS
    with pytest.raises(MeshFormatError, match=r"PLY face 5 has 2 vertex indices"):
        parse_ply(ascii_ply_cube(CUBE_QUADS[:5] + [[1, 5]]))
    with pytest.raises(MeshFormatError, match=r"'face' is truncated or malformed at record 5"):
        parse_ply(ascii_ply_cube(CUBE_QUADS)[: -len(" 5 7 3\n")])
    with pytest.raises(MeshFormatError, match=r"'vertex' is truncated or malformed at record 7"):
        data = ascii_ply_cube([])
        parse_ply(data[: data.rindex(b"\n", 0, -1)])  # the last vertex line is gone
    with pytest.raises(MeshFormatError, match=r"PLY face 6 has 2 vertex indices"):
        parse_ply(_binary_ply("<", [*CUBE_QUADS, [0, 1]]))


def test_off_polygons_and_header_variants() -> None:
    v = "\n".join(" ".join(map(str, r)) for r in CUBE_VERTS.tolist())
    f = "\n".join("4 " + " ".join(map(str, q)) + " 255 0 0" for q in CUBE_QUADS)  # colours
    m = parse_off(f"OFF\n# c\n8 6 12\n{v}\n{f}\n".encode())
    assert m.face_size.tolist() == [4] * 6 and len(m.edges()) == 12
    same = parse_off(f"OFF 8 6 12\n{v}\n{f}\n".encode())  # counts on the header line
    np.testing.assert_array_equal(same.face_index, m.face_index)
    with pytest.raises(MeshFormatError, match="truncated"):
        parse_off(f"OFF\n8 6 0\n{v}\n".encode())


def test_ply_ascii_with_extra_properties() -> None:
    verts = "\n".join(" ".join(map(str, [*r, 0.0])) for r in CUBE_VERTS.tolist())
    faces = "\n".join(f"{len(q)} " + " ".join(map(str, q)) + " 7" for q in CUBE_QUADS)
    m = parse_ply(_ply_header("ascii", 8, 6) + f"{verts}\n{faces}\n".encode())
    np.testing.assert_allclose(m.vertices, CUBE_VERTS)
    assert [p.tolist() for p in m.polygons()] == CUBE_QUADS


@pytest.mark.parametrize("order", ["<", ">"])
def test_ply_binary_both_endians(order: str) -> None:
    polys = CUBE_QUADS[:5] + [[1, 5, 3], [5, 7, 3]]  # mixed sizes: the per-record path
    m = parse_ply(_binary_ply(order, polys))
    np.testing.assert_allclose(m.vertices, CUBE_VERTS)
    assert [p.tolist() for p in m.polygons()] == polys


def test_ply_vertex_index_name_and_errors() -> None:
    data = _binary_ply("<", CUBE_QUADS).replace(b"vertex_indices", b"vertex_index")
    assert parse_ply(data).num_faces == 6
    with pytest.raises(MeshFormatError, match="truncated"):
        parse_ply(_binary_ply("<", CUBE_QUADS)[:-10])
    with pytest.raises(MeshFormatError, match="format"):
        parse_ply(_binary_ply("<", CUBE_QUADS).replace(b"binary_little_endian", b"binary_x"))
    with pytest.raises(MeshFormatError):
        parse_ply(b"solid not a ply")


def test_glb_box_and_stl(tmp_path: Path) -> None:
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    for ext in ("glb", "stl"):
        path = tmp_path / f"box.{ext}"
        path.write_bytes(box.export(file_type=ext))
        m = load_mesh(path)
        assert m.num_faces == 12 and m.counts()["num_tri"] == 12
        np.testing.assert_allclose(m.vertices.min(0), [-0.5, -1.0, -1.5], atol=1e-6)
        np.testing.assert_allclose(m.vertices.max(0), [0.5, 1.0, 1.5], atol=1e-6)


def test_gltf_scene_nodes_are_flattened_with_transforms(tmp_path: Path) -> None:
    scene = trimesh.Scene()
    box = trimesh.creation.box()
    for name, x in (("left", -2.0), ("right", 3.0)):
        scene.add_geometry(
            box, node_name=name, transform=trimesh.transformations.translation_matrix([x, 0, 0])
        )
    scene.export(tmp_path / "s.gltf")
    m = load_mesh(tmp_path / "s.gltf")
    assert m.num_faces == 24
    np.testing.assert_allclose(m.vertices.min(0), [-2.5, -0.5, -0.5], atol=1e-6)
    np.testing.assert_allclose(m.vertices.max(0), [3.5, 0.5, 0.5], atol=1e-6)


def test_unreadable_inputs_raise_format_error(tmp_path: Path) -> None:
    (tmp_path / "g.glb").write_bytes(b"\x00\x01not a glb" * 50)
    (tmp_path / "m.fbx").write_bytes(b"")
    for name in ("g.glb", "m.fbx"):
        with pytest.raises(MeshFormatError):
            load_mesh(tmp_path / name)


def test_welded_merges_exact_duplicates_only() -> None:
    # Two triangles of a square whose shared edge is split (a GLB-style attribute seam),
    # plus a vertex 1e-9 away from a corner, which is a different position and stays.
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0], [1e-9, 0, 0]])
    m = PolyMesh.from_triangles(v, [[0, 1, 2], [3, 4, 5], [6, 1, 2]])
    w = m.welded()
    assert w.num_vertices == 5 and w.num_faces == 3
    np.testing.assert_array_equal(w.face_size, m.face_size)
    # every corner still sits where it was
    np.testing.assert_array_equal(w.vertices[w.face_index], m.vertices[m.face_index])
    assert len(w.edges()) == 7 and len(m.edges()) == 8  # the seam edge is shared once welded
