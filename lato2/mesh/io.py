"""Load any supported mesh file into a PolyMesh.

OBJ, OFF and PLY are parsed here (not by trimesh) because they can hold quads and n-gons and
trimesh would triangulate them, inventing diagonals that were never authored. GLB, glTF and
STL store triangles only, so trimesh loads them; a scene is flattened with node transforms.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lato2.mesh.obj import MeshFormatError, load_obj
from lato2.mesh.polymesh import PolyMesh

TRIANGLE_FORMATS = (".glb", ".gltf", ".stl")

# PLY scalar type names (both spellings) -> numpy kind + size.
_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_FACE_LISTS = ("vertex_indices", "vertex_index")


def _polys_from_lists(vertices: np.ndarray, polys: list[np.ndarray], what: str) -> PolyMesh:
    """Shared tail of the OFF/PLY readers: bounds-check indices, then build the mesh."""
    nv = len(vertices)
    for i, p in enumerate(polys):
        if len(p) < 3:  # dropping it would hide a lost face
            raise MeshFormatError(
                f"{what} face {i} has {len(p)} vertex indices, a face needs at least 3"
            )
        if p.min() < 0 or p.max() >= nv:
            raise MeshFormatError(f"{what} face {i} refers to a missing vertex")
    return PolyMesh.from_polygons(vertices, polys)


# ---------------------------------------------------------------------------------------- OFF
def parse_off(data: bytes) -> PolyMesh:
    """ASCII OFF (also COFF/NOFF headers: extra per-vertex columns are ignored)."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MeshFormatError("OFF is not ASCII text (binary OFF is not supported)") from exc
    # (line number, content) of the non-blank lines, so errors can name the line
    lines = [(n, ln.split("#", 1)[0].strip()) for n, ln in enumerate(text.splitlines(), 1)]
    lines = [(n, ln) for n, ln in lines if ln]
    magic, _, counts = lines[0][1].partition(" ") if lines else ("", "", "")
    if magic not in ("OFF", "COFF", "NOFF", "CNOFF", "NCOFF", "STOFF", "STCOFF"):
        raise MeshFormatError(f"OFF header missing or unsupported ({magic[:16]!r})")
    rest = ([(lines[0][0], counts.strip())] if counts.strip() else []) + lines[1:]
    lineno = rest[0][0] if rest else 1
    try:
        nv, nf = (int(t) for t in rest[0][1].split()[:2])
        if nv < 0 or nf < 0 or len(rest) < 1 + nv + nf:
            raise MeshFormatError(
                f"truncated: the header declares {nv} vertices and {nf} faces, "
                f"the file holds {max(len(rest) - 1, 0)} non-blank lines after it"
            )
        verts = []
        for lineno, ln in rest[1 : 1 + nv]:  # noqa: B007 - the except names it
            xyz = ln.split()[:3]
            if len(xyz) < 3:
                raise MeshFormatError(f"vertex needs 3 coordinates, got {len(xyz)}")
            verts.append([float(t) for t in xyz])
        polys = []
        for lineno, ln in rest[1 + nv : 1 + nv + nf]:  # noqa: B007 - the except names it
            tok = ln.split()
            k = int(tok[0])
            if len(tok) < 1 + k:
                raise MeshFormatError(f"face declares {k} indices but has {len(tok) - 1}")
            if k < 3:
                raise MeshFormatError(f"face has {k} vertex indices, a face needs at least 3")
            polys.append(np.array(tok[1 : 1 + k], dtype=np.int64))
    except (ValueError, IndexError) as exc:
        raise MeshFormatError(f"OFF line {lineno}: {exc}") from exc
    return _polys_from_lists(np.asarray(verts, np.float64).reshape(-1, 3), polys, "OFF")


# ---------------------------------------------------------------------------------------- PLY
@dataclass
class _PlyProp:
    name: str
    dtype: str  # scalar type, or the item type of a list
    count_dtype: str | None = None  # set for list properties


@dataclass
class _PlyElement:
    name: str
    count: int
    props: list[_PlyProp]


def _ply_type(name: str) -> str:
    if name not in _PLY_TYPES:
        raise MeshFormatError(f"unknown PLY type {name!r}")
    return _PLY_TYPES[name]


def _parse_ply_header(data: bytes) -> tuple[str, list[_PlyElement], int]:
    """(format, elements, byte offset of the body)."""
    if not data.startswith(b"ply"):
        raise MeshFormatError("PLY magic 'ply' missing")
    end = data.find(b"end_header")
    if end < 0:
        raise MeshFormatError("PLY header has no end_header")
    body = data.index(b"\n", end) + 1 if b"\n" in data[end:] else len(data)
    fmt = ""
    elements: list[_PlyElement] = []
    try:
        header = data[:end].decode("ascii")
    except UnicodeDecodeError as exc:
        raise MeshFormatError("PLY header is not ASCII") from exc
    for line in header.splitlines()[1:]:
        tok = line.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        if tok[0] == "format" and len(tok) >= 2:
            fmt = tok[1]
        elif tok[0] == "element" and len(tok) == 3:
            try:
                elements.append(_PlyElement(tok[1], int(tok[2]), []))
            except ValueError as exc:
                raise MeshFormatError(f"bad PLY element line {line!r}") from exc
        elif tok[0] == "property" and elements:
            if len(tok) == 5 and tok[1] == "list":
                prop = _PlyProp(tok[4], _ply_type(tok[3]), _ply_type(tok[2]))
            elif len(tok) == 3:
                prop = _PlyProp(tok[2], _ply_type(tok[1]))
            else:
                raise MeshFormatError(f"bad PLY property line {line!r}")
            elements[-1].props.append(prop)
        else:
            raise MeshFormatError(f"bad PLY header line {line!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise MeshFormatError(f"unknown PLY format {fmt!r}")
    if any(e.count < 0 for e in elements):
        raise MeshFormatError("negative PLY element count")
    return fmt, elements, body


def _read_binary_element(
    buf: memoryview, pos: int, el: _PlyElement, order: str
) -> tuple[dict[str, np.ndarray | list[np.ndarray]], int]:
    """Read one element; fixed-size records in bulk, list records one by one."""
    if not any(p.count_dtype for p in el.props):
        dt = np.dtype([(p.name, order + p.dtype) for p in el.props])
        n = el.count * dt.itemsize
        if pos + n > len(buf):
            raise MeshFormatError(f"PLY is truncated in element {el.name!r}")
        rec = np.frombuffer(buf, dtype=dt, count=el.count, offset=pos)
        return {p.name: rec[p.name] for p in el.props}, pos + n
    out: dict[str, list] = {p.name: [] for p in el.props}
    for _ in range(el.count):
        for p in el.props:
            if p.count_dtype:
                cdt = np.dtype(order + p.count_dtype)
                if pos + cdt.itemsize > len(buf):
                    raise MeshFormatError(f"PLY is truncated in element {el.name!r}")
                k = int(np.frombuffer(buf, cdt, 1, pos)[0])
                pos += cdt.itemsize
                idt = np.dtype(order + p.dtype)
                if k < 0 or pos + k * idt.itemsize > len(buf):
                    raise MeshFormatError(f"PLY is truncated in element {el.name!r}")
                out[p.name].append(np.frombuffer(buf, idt, k, pos).astype(np.int64))
                pos += k * idt.itemsize
            else:
                dt = np.dtype(order + p.dtype)
                if pos + dt.itemsize > len(buf):
                    raise MeshFormatError(f"PLY is truncated in element {el.name!r}")
                out[p.name].append(np.frombuffer(buf, dt, 1, pos)[0])
                pos += dt.itemsize
    return out, pos


def _read_ascii_element(
    tokens: list[str], pos: int, el: _PlyElement
) -> tuple[dict[str, np.ndarray | list[np.ndarray]], int]:
    out: dict[str, list] = {p.name: [] for p in el.props}
    i = 0
    try:
        for i in range(el.count):  # noqa: B007 - the except names it
            for p in el.props:
                if p.count_dtype:
                    k = int(tokens[pos])
                    out[p.name].append(np.array(tokens[pos + 1 : pos + 1 + k], dtype=np.int64))
                    if len(out[p.name][-1]) != k:
                        raise IndexError("list runs past the end")
                    pos += 1 + k
                else:
                    out[p.name].append(float(tokens[pos]))
                    pos += 1
    except (IndexError, ValueError) as exc:
        raise MeshFormatError(
            f"PLY element {el.name!r} is truncated or malformed at record {i} of {el.count}"
        ) from exc
    return out, pos


def parse_ply(data: bytes) -> PolyMesh:
    """PLY ascii / binary little / big endian: vertex x,y,z and a face index list."""
    fmt, elements, body = _parse_ply_header(data)
    names = [e.name for e in elements]
    if "vertex" not in names:
        raise MeshFormatError("PLY has no vertex element")
    got: dict[str, dict] = {}
    if fmt == "ascii":
        tokens = data[body:].decode("ascii", errors="replace").split()
        pos = 0
        for el in elements:
            got[el.name], pos = _read_ascii_element(tokens, pos, el)
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        buf = memoryview(data)
        pos = body
        for el in elements:
            got[el.name], pos = _read_binary_element(buf, pos, el, order)
    vert = got["vertex"]
    if not all(k in vert for k in "xyz"):
        raise MeshFormatError("PLY vertex element lacks x, y or z")
    v = np.stack([np.asarray(vert[k], dtype=np.float64) for k in "xyz"], axis=1)
    face = got.get("face", {})
    key = next((k for k in _FACE_LISTS if k in face), None)
    if face and key is None:
        raise MeshFormatError("PLY face element has no vertex_indices list")
    polys = [np.asarray(p, dtype=np.int64) for p in face.get(key, [])] if key else []
    return _polys_from_lists(v, polys, "PLY")


# ----------------------------------------------------------------------------- trimesh formats
def load_triangle_file(path: Path) -> PolyMesh:
    """GLB/glTF/STL via trimesh; scenes are flattened with node transforms applied.

    ``process=False`` keeps trimesh from merging or dropping anything: the cleanup stage does
    that explicitly, with its own recorded parameters. ``skip_materials`` avoids decoding
    textures we never use, which dominate the load time of a textured glTF.
    """
    import trimesh

    try:
        m = trimesh.load(str(path), force="mesh", process=False, skip_materials=True)
    except Exception as exc:  # trimesh raises many types on bad bytes
        raise MeshFormatError(f"{type(exc).__name__}: {exc}") from exc
    if not isinstance(m, trimesh.Trimesh):
        raise MeshFormatError(f"no triangle geometry (got {type(m).__name__})")
    return PolyMesh.from_triangles(np.asarray(m.vertices), np.asarray(m.faces))


# ---------------------------------------------------------------------------------- dispatch
def load_mesh(path: str | Path) -> PolyMesh:
    """Load by extension. Raises MeshFormatError (with a short reason) on unreadable input."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".obj":
        return load_obj(path)
    if ext == ".off":
        return parse_off(path.read_bytes())
    if ext == ".ply":
        return parse_ply(path.read_bytes())
    if ext in TRIANGLE_FORMATS:
        return load_triangle_file(path)
    raise MeshFormatError(f"unsupported extension {ext!r}")
