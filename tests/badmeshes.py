"""A generated corpus of bad mesh files (and a few good ones) for robustness tests.

``write_bad_corpus(folder)`` writes one file per failure mode and returns, for each relative
path, the status prefix the ingest stage must record for it. Everything is generated from
fixed bytes or a fixed seed, so the corpus is identical on every run.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

CUBE_VERTS = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
CUBE_QUADS = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]


def obj_text(vertices: np.ndarray, polygons: list[list[int]]) -> str:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(vertices, float).tolist()]
    lines += ["f " + " ".join(str(i + 1) for i in p) for p in polygons]
    return "\n".join(lines) + "\n"


def cube_obj(scale: float = 1.0, shift: float = 0.0) -> str:
    return obj_text(CUBE_VERTS * scale + shift, CUBE_QUADS)


def cut_cube_obj() -> str:
    """The cube's OBJ cut off in the middle of its last face line (line 14: ``f 2 6``)."""
    text = cube_obj()
    assert text.endswith("f 2 6 8 4\n")
    return text[: -len(" 8 4\n")]


def ascii_ply_cube(polygons: list[list[int]]) -> bytes:
    """An ascii PLY of the cube's vertices with ``polygons`` (the header declares them all)."""
    head = (
        f"ply\nformat ascii 1.0\nelement vertex {len(CUBE_VERTS)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        f"element face {len(polygons)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    body = [" ".join(repr(c) for c in v) for v in CUBE_VERTS.tolist()]
    body += [f"{len(p)} " + " ".join(map(str, p)) for p in polygons]
    return (head + "\n".join(body) + "\n").encode()


def box_glb() -> bytes:
    import trimesh

    return trimesh.creation.box(extents=(1.0, 2.0, 3.0)).export(file_type="glb")


def write_good_corpus(folder: Path, count: int = 6) -> list[str]:
    """``count`` small valid meshes in several formats; returns their relative paths."""
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for i in range(count):
        if i % 3 == 2:
            name = f"good/box_{i}.glb"
            (folder / "good").mkdir(exist_ok=True)
            (folder / name).write_bytes(box_glb())
        elif i % 3 == 1:
            name = f"good/cube_{i}.off"
            (folder / "good").mkdir(exist_ok=True)
            v = CUBE_VERTS * (i + 1)
            body = [f"OFF\n{len(v)} {len(CUBE_QUADS)} 0"]
            body += [" ".join(repr(c) for c in row) for row in v.tolist()]
            body += ["4 " + " ".join(map(str, q)) for q in CUBE_QUADS]
            (folder / name).write_text("\n".join(body) + "\n")
        else:
            name = f"cube_{i}.obj"
            (folder / name).write_text(cube_obj(scale=i + 1, shift=-i))
        names.append(name)
    return names


def write_bad_corpus(folder: Path) -> dict[str, str]:
    """Write the bad-input corpus into ``folder``; {relative path: expected status prefix}."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1234)
    files: dict[str, tuple[bytes, str]] = {
        "empty.obj": (b"", "empty"),
        "truncated.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1\n", "load_error"),
        "nan.obj": (b"v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n", "non_finite"),
        "inf.off": (b"OFF\n3 1 0\n0 0 0\n1 0 inf\n0 1 0\n3 0 1 2\n", "non_finite"),
        "garbage.glb": (rng.bytes(4096), "load_error"),
        "truncated.glb": (box_glb()[:700], "load_error"),
        "zero_faces.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "empty"),
        "missing_vertex.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "load_error"),
        "collinear.obj": (
            b"v 0 0 0\nv 1 0 0\nv 2 0 0\nv 3 0 0\nf 1 2 3\nf 2 3 4\n",
            "empty_after_cleanup",
        ),
        "bad_header.ply": (
            b"ply\nformat ascii 1.0\nelement vertex three\nproperty float x\nend_header\n",
            "load_error",
        ),
        "truncated_binary.ply": (_truncated_binary_ply(), "load_error"),
        "binary_nul.obj": (b"v 0 0 0\x00\x01\x02garbage", "load_error"),
        "bad.off": (b"OFF\n3 1\n0 0 0\n", "load_error"),
        # cut off inside the last line: a face with 2 of its 4 corners must not pass as ok
        "cut_face.obj": (cut_cube_obj().encode(), "load_error"),
        "short_face.off": (b"OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n2 0 1\n", "load_error"),
        "short_face.ply": (ascii_ply_cube(CUBE_QUADS[:5] + [[1, 5]]), "load_error"),
        "truncated_ascii.ply": (ascii_ply_cube(CUBE_QUADS)[:-6], "load_error"),
    }
    for name, (data, _) in files.items():
        (folder / name).write_bytes(data)
    return {name: status for name, (_, status) in files.items()}


def _truncated_binary_ply() -> bytes:
    header = (
        b"ply\nformat binary_little_endian 1.0\nelement vertex 8\n"
        b"property float x\nproperty float y\nproperty float z\n"
        b"element face 6\nproperty list uchar int vertex_indices\nend_header\n"
    )
    return header + np.zeros(2 * 3, "<f4").tobytes()  # 2 of the 8 declared vertices


def write_big_obj(path: Path, target_bytes: int) -> None:
    """A valid OBJ of at least ``target_bytes`` (a cube plus padding comments)."""
    buf = io.StringIO()
    buf.write(cube_obj())
    while buf.tell() < target_bytes:
        buf.write("# padding " + "x" * 100 + "\n")
    path.write_text(buf.getvalue())
