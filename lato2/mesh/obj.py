"""Polygon-preserving Wavefront OBJ reader and writer.

trimesh triangulates OBJ quads on load; we parse ``f`` records ourselves so the authored
polygons (and hence the ground-truth edge set) are kept.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lato2.mesh.polymesh import PolyMesh
from lato2.utils.atomic import write_text


class MeshFormatError(ValueError):
    """A file that cannot be parsed as a mesh (truncated, garbage, wrong format)."""


def _index(tok: str, nverts: int) -> int:
    i = int(tok.split("/", 1)[0])
    if i == 0:
        raise MeshFormatError("OBJ face index 0 (indices are 1-based)")
    return i - 1 if i > 0 else nverts + i


def parse_obj(text: str) -> PolyMesh:
    """Vertices and polygons of OBJ ``text``. A record that would lose data (a vertex with
    fewer than 3 coordinates, a face with fewer than 3 corners, as a file cut off inside its
    last line leaves it) is a :class:`MeshFormatError` naming the line, never a silent drop."""
    verts: list[list[float]] = []
    polys: list[list[int]] = []
    face_lines: list[int] = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        head, _, rest = line.partition(" ")
        try:
            if head == "v":
                xyz = rest.split()
                if len(xyz) < 3:
                    raise MeshFormatError(f"vertex needs 3 coordinates, got {len(xyz)}")
                verts.append([float(xyz[0]), float(xyz[1]), float(xyz[2])])
            elif head == "f":
                idx = [_index(t, len(verts)) for t in rest.split()]
                if len(idx) < 3:
                    raise MeshFormatError(
                        f"face has {len(idx)} vertex indices, a face needs at least 3 "
                        "(truncated file?)"
                    )
                polys.append(idx)
                face_lines.append(lineno)
        except ValueError as exc:  # MeshFormatError, or int()/float() on garbage
            raise MeshFormatError(f"line {lineno}: {exc}") from exc
    v = np.asarray(verts, dtype=np.float64).reshape(-1, 3)
    for p, lineno in zip(polys, face_lines, strict=True):
        if min(p) < 0 or max(p) >= len(v):
            raise MeshFormatError(f"line {lineno}: OBJ face refers to a missing vertex")
    return PolyMesh.from_polygons(v, polys)


def load_obj(path: str | Path) -> PolyMesh:
    data = Path(path).read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        try:
            text = data.decode("latin-1")
        except UnicodeDecodeError as exc:  # pragma: no cover - latin-1 decodes anything
            raise MeshFormatError("OBJ is not text") from exc
    if "\x00" in text:
        raise MeshFormatError("OBJ contains NUL bytes (binary garbage)")
    return parse_obj(text)


def format_obj(mesh: PolyMesh) -> str:
    """Deterministic text: same mesh, same bytes (``%.9g`` round-trips float32 exactly)."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices.tolist()]
    for p in mesh.polygons():
        lines.append("f " + " ".join(str(i + 1) for i in p.tolist()))
    return "\n".join(lines) + "\n"


def save_obj(path: str | Path, mesh: PolyMesh) -> None:
    write_text(path, format_obj(mesh))
