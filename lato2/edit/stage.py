"""`lato2 stitch` and `lato2 transform-part`: files in, one edited mesh out.

Every check that needs no model (output format, input files, selection, transform) runs
before the models load, and the output is written once, atomically, at the end: a bad
argument exits with one line and leaves nothing behind.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lato2.config import Params
from lato2.edit.io import save_marked
from lato2.edit.merge import Edit
from lato2.edit.quality import boundary_edges, stretched_faces
from lato2.edit.region import median_edge_length, transition_faces
from lato2.edit.selection import (
    SelectionError,
    parse_rotation,
    parse_translation,
    require_split,
    select_vertices,
)
from lato2.edit.stitch import ALIGNS, stitch
from lato2.edit.transform import naive, transform_part
from lato2.mesh.intersect import self_intersecting_faces
from lato2.mesh.io import MeshFormatError, load_mesh
from lato2.mesh.points import MESH_FORMATS
from lato2.mesh.polymesh import PolyMesh
from lato2.tflow.connect import load_topology_models


def check_output(out: str | Path) -> Path:
    out = Path(out)
    if out.suffix.lower() not in MESH_FORMATS:
        raise ValueError(f"{out}: output must be one of {', '.join(MESH_FORMATS)}")
    return out


def read_mesh(path: str | Path) -> PolyMesh:
    """A mesh with faces, or a one-line `MeshFormatError` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise MeshFormatError(f"{path}: no such file")
    try:
        mesh = load_mesh(path)
    except MeshFormatError as exc:
        raise MeshFormatError(f"{path}: {str(exc).splitlines()[0]}") from None
    if not mesh.num_faces:
        raise MeshFormatError(f"{path}: no faces")
    if not np.isfinite(mesh.vertices).all():
        raise MeshFormatError(f"{path}: non-finite coordinates")
    return mesh


def read_welded(path: str | Path) -> tuple[PolyMesh, np.ndarray]:
    """`read_mesh`, then the vertices at one position merged (`PolyMesh.welded_in_order`:
    GLB and STL split them at every seam), and each file vertex's index in the result."""
    return read_mesh(path).welded_in_order()


def _write(out: Path, edit: Edit) -> dict[str, Any]:
    # the drift reference: the vertices of the kept faces, the inputs where the edit kept them
    m = edit.mesh
    corner_new = np.repeat(np.asarray(edit.new, bool), m.face_size)
    used = np.unique(m.face_index[~corner_new])
    q = save_marked(out, m, edit.new, m.vertices[used] if len(used) else None)
    return {
        "vertices": q["num_vertices"],
        "faces": q["num_faces"],
        "new_faces": q["new_faces"],
        "faces_removed_by_repair": q["repaired"]["removed_faces"],
        "filled_faces": int(edit.filled.sum()),
        "junction_vertices": int(edit.junction.sum()),
        "repeated_faces_dropped": edit.repeated,
    }


def stitch_files(
    inputs: Sequence[str | Path],
    out: str | Path,
    tflow_dir: str | Path,
    tvae_dir: str | Path,
    params: Params,
    align: str = "auto",
    keep_internal: bool = False,
    steps: int | None = None,
    seed: int | None = None,
) -> dict[str, Any]:
    """`lato2 stitch`: the stitched mesh to ``out`` (new faces marked, `save_marked`)."""
    out = check_output(out)
    if len(inputs) < 2:
        raise ValueError("stitch needs at least two meshes")
    if align not in ALIGNS:
        raise ValueError(f"--align must be one of {', '.join(ALIGNS)}, got {align!r}")
    read = [read_welded(p) for p in inputs]
    meshes = [m for m, _ in read]
    models = load_topology_models(tflow_dir, tvae_dir)
    report = _write(out, stitch(meshes, models, params, align, keep_internal, steps, seed))
    return {**report, "merged_vertices": sum(len(inv) - m.num_vertices for m, inv in read)}


def transform_report(mesh: PolyMesh, edit: Edit, naive_mesh: PolyMesh, cross: np.ndarray) -> dict:
    """Stretched and self-intersecting faces of the naive result and ours, the share of the
    faces outside the transition region that the edit kept verbatim, and the boundary edges
    (holes the regeneration left show there; the naive result has the input's)."""
    unit = median_edge_length(mesh.vertices, mesh.edges())
    outside = [tuple(p.tolist()) for p, c in zip(mesh.polygons(), cross, strict=True) if not c]
    have = {tuple(p.tolist()) for p in edit.mesh.polygons()}
    kept = sum(p in have for p in outside) / max(len(outside), 1)
    return {
        "input_stretched": stretched_faces(mesh, unit),
        "naive_stretched": stretched_faces(naive_mesh, unit),
        "ours_stretched": stretched_faces(edit.mesh, unit),
        "naive_self_intersecting": self_intersecting_faces(naive_mesh),
        "ours_self_intersecting": self_intersecting_faces(edit.mesh),
        "transition_faces": int(cross.sum()),
        "input_boundary_edges": len(boundary_edges(mesh)),
        "ours_boundary_edges": len(boundary_edges(edit.mesh)),
        "kept_outside_share": kept,
    }


def transform_file(
    mesh_path: str | Path,
    select: str,
    out: str | Path,
    tflow_dir: str | Path,
    tvae_dir: str | Path,
    params: Params,
    rotate: str | None = None,
    translate: str | None = None,
    steps: int | None = None,
    seed: int | None = None,
) -> dict[str, Any]:
    """`lato2 transform-part`: the edited mesh to ``out`` and the naive-vs-ours report."""
    out = check_output(out)
    if (rotate is None) == (translate is None):
        raise SelectionError("give exactly one of --rotate AXIS,DEG and --translate X,Y,Z")
    rot = None if rotate is None else parse_rotation(rotate)
    shift = None if translate is None else parse_translation(translate)
    mesh, inv = read_welded(mesh_path)
    sel = np.zeros(mesh.num_vertices, bool)
    sel[inv[select_vertices(select, mesh.vertices[inv])]] = True  # ids: are the file's own
    require_split(sel, select)  # merged vertices can make a partial selection whole
    models = load_topology_models(tflow_dir, tvae_dir)
    edit = transform_part(mesh, sel, models, params, rot, shift, steps, seed)
    report = transform_report(mesh, edit, naive(mesh, sel, rotate=rot, translate=shift),
                              transition_faces(mesh, sel))  # fmt: skip
    return {**_write(out, edit), **report, "merged_vertices": len(inv) - mesh.num_vertices}
