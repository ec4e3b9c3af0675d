"""Vertex sets and point clouds in and out of user files, and meshes back out.

`connect` takes a bare vertex set and `generate` a condition cloud; both accept the formats
people keep such data in: PLY (faces, if any, ignored), OBJ (``v`` lines; faces ignored),
XYZ / TXT (whitespace columns ``x y z [nx ny nz]``) and NPY (``[N,3]`` or ``[N,6]``). Each
failure is a `MeshFormatError` with a one-line reason. A mesh goes out edge-manifold and
with its quality report beside it (`save_mesh`): the project's rule for every mesh it writes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from lato2.mesh.io import MeshFormatError
from lato2.mesh.manifold import make_edge_manifold
from lato2.mesh.obj import save_obj
from lato2.mesh.polymesh import PolyMesh
from lato2.mesh.quality import quality_report
from lato2.utils.atomic import atomic_path, write_json

POINT_FORMATS = (".ply", ".obj", ".xyz", ".txt", ".npy")
MESH_FORMATS = (".obj", ".ply", ".glb")


def _obj_vertices(path: Path) -> np.ndarray:
    rows = []
    for lineno, raw in enumerate(path.read_text(errors="replace").splitlines(), 1):
        parts = raw.split("#", 1)[0].split()
        if parts and parts[0] == "v":
            try:
                rows.append([float(x) for x in parts[1:4]])
            except ValueError:
                raise MeshFormatError(f"{path}: line {lineno}: bad vertex") from None
            if len(rows[-1]) < 3:
                raise MeshFormatError(f"{path}: line {lineno}: vertex needs 3 coordinates")
    return np.asarray(rows, np.float64).reshape(-1, 3)


def load_points(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """``(points [N,3], normals [N,3] or None)`` from a point or mesh file, float64."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in POINT_FORMATS:
        raise MeshFormatError(
            f"{path}: unsupported extension {ext!r} (use {', '.join(POINT_FORMATS)})"
        )
    if not path.is_file():
        raise MeshFormatError(f"{path}: no such file")
    normals = None
    try:
        if ext == ".npy":
            a = np.load(path, allow_pickle=False)
        elif ext in (".xyz", ".txt"):
            a = np.loadtxt(path, ndmin=2)
        elif ext == ".obj":
            a = _obj_vertices(path)
        else:
            import trimesh

            geo = trimesh.load(path, process=False)
            a = np.asarray(geo.vertices, np.float64)
            n = getattr(geo, "vertex_normals", None) if hasattr(geo, "faces") else None
            normals = None if n is None else np.asarray(n, np.float64)
    except MeshFormatError:
        raise
    except Exception as exc:  # numpy / trimesh parse errors of every kind
        raise MeshFormatError(
            f"{path}: cannot read points: {str(exc).splitlines()[0][:120]}"
        ) from None
    a = np.asarray(a, np.float64)
    if a.ndim != 2 or a.shape[1] not in (3, 6):
        raise MeshFormatError(f"{path}: expected [N,3] or [N,6] values, got shape {a.shape}")
    if a.shape[1] == 6:
        a, normals = a[:, :3], a[:, 3:]
    if not len(a):
        raise MeshFormatError(f"{path}: no points")
    if not np.isfinite(a).all():
        raise MeshFormatError(f"{path}: non-finite coordinates")
    return a, normals


def report_path(path: str | Path) -> Path:
    """Where `save_mesh` puts a mesh's quality report: ``out.obj`` -> ``out.obj.report.json``."""
    return Path(f"{path}.report.json")


def save_mesh(
    path: str | Path, mesh: PolyMesh, reference: np.ndarray | None = None, report: bool = True
) -> dict[str, Any] | None:
    """Write ``mesh`` made edge-manifold (`lato2.mesh.manifold.make_edge_manifold`; a mesh
    that already is one is written as it is) and, with ``report``, its quality report
    (`lato2.mesh.quality.quality_report` against ``reference`` points, in the mesh's frame,
    plus the repair's counts under ``repaired``) to `report_path`; returns the report.

    OBJ keeps the polygons; PLY and GLB go through trimesh as fan triangles. Each file is
    atomic, the report written after the mesh, so a report always describes a whole mesh.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in MESH_FORMATS:
        raise MeshFormatError(f"{path}: unsupported output {ext!r} (use {', '.join(MESH_FORMATS)})")
    mesh, repaired = make_edge_manifold(mesh)
    if ext == ".obj":
        save_obj(path, mesh)
    else:
        import trimesh

        tris, _ = mesh.triangulate()
        tm = trimesh.Trimesh(mesh.vertices, tris, process=False)
        with atomic_path(path) as tmp:
            tm.export(str(tmp), file_type=ext[1:])
    return write_report(path, mesh, reference, repaired) if report else None


def write_report(
    path: str | Path,
    mesh: PolyMesh,
    reference: np.ndarray | None,
    repaired: dict[str, int],
    **extra: Any,
) -> dict[str, Any]:
    """The quality report of the written ``mesh`` (with the repair's counts and ``extra``
    keys) to `report_path` of ``path``, atomically; returned. Every mesh writer calls it
    after its mesh file, so a report always describes a whole mesh."""
    out = {**quality_report(mesh, reference), "repaired": repaired, **extra}
    write_json(report_path(path), out)
    return out
