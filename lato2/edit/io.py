"""Writing an edited mesh, edge-manifold, with its new faces marked and its quality report
(kept here, not in `lato2.mesh`, so that editing changes no code the data stages depend on).

OBJ: the kept faces in face group ``kept``, the regenerated ones in ``new`` (polygons kept,
`format_obj`'s bytes otherwise, but each coordinate written as Python's shortest repr that
reads back as the same float64: ``%.9g`` moves a float64 input's vertices, and the faces an
edit keeps should come back exactly where they were). PLY / GLB (fan triangles, as `save_mesh`): new faces red
(RGBA `NEW_COLOUR`), kept ones grey.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from lato2.mesh.manifold import manifold_sources
from lato2.mesh.obj import format_obj
from lato2.mesh.points import MESH_FORMATS, write_report
from lato2.mesh.polymesh import PolyMesh
from lato2.utils.atomic import atomic_path, write_text

NEW_COLOUR = np.array([220, 40, 40, 255], np.uint8)
KEPT_COLOUR = np.array([180, 180, 180, 255], np.uint8)


def grouped_obj(mesh: PolyMesh, new: np.ndarray) -> str:
    """`format_obj` text with a ``g kept`` / ``g new`` line where each group starts; the new
    faces must come after the kept ones (as `merge.regenerate` orders them)."""
    new = np.asarray(new, bool)
    if new.size and (np.diff(new.astype(int)) < 0).any():
        raise ValueError("new faces must follow the kept ones")
    lines = format_obj(mesh).splitlines()
    exact = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(mesh.vertices, np.float64).tolist()]
    at = [k for k, line in enumerate(lines) if line.startswith("v ")]
    if len(at) == len(exact):
        for k, line in zip(at, exact, strict=True):
            lines[k] = line
    first = next((k for k, line in enumerate(lines) if line.startswith("f ")), len(lines))
    n_kept = int((~new).sum())
    groups = [(first + n_kept, "g new")] if new.any() else []
    if n_kept:
        groups.append((first, "g kept"))
    for at, line in sorted(groups, reverse=True):
        lines.insert(at, line)
    return "\n".join(lines) + "\n"


def save_marked(
    path: str | Path, mesh: PolyMesh, new: np.ndarray, reference: np.ndarray | None = None
) -> dict[str, Any]:
    """The mesh made edge-manifold (`manifold_sources`: the marks follow the polygons it
    keeps) to OBJ, PLY or GLB with its ``new`` [F] faces marked (module docstring), and its
    quality report beside it (`lato2.mesh.points.write_report`, against ``reference``
    points, with ``new_faces``); returns the report."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in MESH_FORMATS:
        raise ValueError(f"{path}: output must be one of {', '.join(MESH_FORMATS)}")
    mesh, repaired, src = manifold_sources(mesh)
    new = np.asarray(new, bool)[src]
    if ext == ".obj":
        write_text(path, grouped_obj(mesh, new))
    else:
        import trimesh

        tris, poly = mesh.triangulate()
        colours = np.where(new[poly, None], NEW_COLOUR, KEPT_COLOUR)
        tm = trimesh.Trimesh(mesh.vertices, tris, face_colors=colours, process=False)
        with atomic_path(path) as tmp:
            tm.export(str(tmp), file_type=ext[1:])
    return write_report(path, mesh, reference, repaired, new_faces=int(new.sum()))
