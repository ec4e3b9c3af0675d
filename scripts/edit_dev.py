"""Dev-set figures of issue 14's editing (docs/experiments.md, Session 8, "Editing").

Meshes: real meshes of the --meshes folder that data/raw and tests/data
do not hold, one connected component, at most --max-vertices; each normalised to the cube.

- Stitching: each mesh cut by the plane x = 0 (``--cut-axis``, ``--cut-at median``: the
  vertices' median instead), the faces that straddle it removed (a gap of one face);
  ``rejoin``: its two halves stitched back; ``swap``: the left half of one mesh with the
  right half of the next. The seam's vertices: the junction and the ends of
  the halves' boundary edges (the same set whatever the junction rule). Reported: the
  components holding a seam vertex (target 1), the boundary edges at the seam (both ends
  seam vertices) against the halves' boundary edges, self-intersecting faces (of the halves
  also with their repeated faces dropped, as the stitch drops them). What a user sees of the
  result: its non-manifold edges (edges of more than two faces), its face-connected
  components (faces joined through shared edges) against the whole mesh's, and (``rejoin``)
  the share of the halves' faces further than 10% of the diagonal from the cut that it
  keeps exactly (compared by corner positions, as indices change).
- Part transformation: the vertices above the 70th percentile of x, rotated 30 degrees
  about z: stretched and self-intersecting faces, naive (old connectivity) against ours,
  the share of faces outside the transition region kept verbatim, and the non-manifold
  edges of the input and of the result.

    python scripts/edit_dev.py --meshes DIR --tflow build/tflow --tvae build/tvae [--gallery PNG]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from lato2.config import load_params
from lato2.config.profile import deep_merge
from lato2.edit.merge import Edit
from lato2.edit.plot import edits_png
from lato2.edit.quality import boundary_edges, components_touching
from lato2.edit.region import transition_faces
from lato2.edit.selection import select_vertices
from lato2.edit.stage import read_mesh, transform_report
from lato2.edit.stitch import stitch
from lato2.edit.transform import naive, transform_part
from lato2.mesh.intersect import self_intersecting_faces
from lato2.mesh.normalize import normalize
from lato2.mesh.polymesh import PolyMesh
from lato2.mesh.quality import edge_components
from lato2.tflow.connect import TopologyModels, load_topology_models

ROOT = Path(__file__).resolve().parents[1]


def dev_meshes(folder: Path, max_vertices: int) -> dict[str, PolyMesh]:
    known = {p.stem for d in ("data/raw", "tests/data") for p in (ROOT / d).iterdir()}
    out = {}
    for p in sorted(folder.iterdir()):
        if p.suffix.lower() != ".obj" or p.stem in known:
            continue
        m = read_mesh(p)
        if m.num_vertices <= max_vertices and m.num_components() == 1:
            out[p.stem] = normalize(m)
    return out


AXES = "xyz"


def cut_value(mesh: PolyMesh, axis: int, at: str) -> float:
    """Where the cut plane crosses ``axis``: 0 (``zero``) or the vertices' median."""
    return float(np.median(mesh.vertices[:, axis])) if at == "median" else 0.0


def half(mesh: PolyMesh, left: bool, axis: int = 0, at: str = "zero") -> PolyMesh:
    """The faces wholly on one side of the cut plane (`cut_value`), vertices compacted."""
    x = mesh.vertices[:, axis][mesh.face_index] - cut_value(mesh, axis, at)
    side = (x < 0) if left else (x >= 0)
    keep = np.minimum.reduceat(side.astype(int), mesh.face_offsets[:-1]) > 0
    polys = [p for p, k in zip(mesh.polygons(), keep, strict=True) if k]
    used = np.unique(np.concatenate(polys))
    remap = np.full(mesh.num_vertices, -1)
    remap[used] = np.arange(used.size)
    return PolyMesh.from_polygons(mesh.vertices[used], [remap[p] for p in polys])


def non_manifold_edges(mesh: PolyMesh) -> int:
    """Edges of more than two polygons."""
    _, counts = np.unique(np.sort(mesh.half_edges(), axis=1), axis=0, return_counts=True)
    return int((counts > 2).sum())


def _corner_keys(mesh: PolyMesh) -> list[tuple]:
    return [tuple(sorted(map(tuple, mesh.vertices[p].tolist()))) for p in mesh.polygons()]


def far_kept(
    a: PolyMesh, b: PolyMesh, result: PolyMesh, diag: float, axis: int = 0, plane: float = 0.0
) -> float | None:
    """The share of the halves' faces further than 10% of ``diag`` from the cut (the plane
    ``axis`` = ``plane``, the face's nearest corner) that ``result`` has exactly (by corner
    positions); None when no face is that far (a mesh thin across the cut)."""
    have = set(_corner_keys(result))
    far = []
    for h in (a, b):
        x = np.abs(h.vertices[h.face_index, axis] - plane)
        d = np.minimum.reduceat(x, h.face_offsets[:-1])
        far += [k for k, f in zip(_corner_keys(h), d > 0.1 * diag, strict=True) if f]
    return sum(k in have for k in far) / len(far) if far else None


def stitch_row(
    a: PolyMesh,
    b: PolyMesh,
    models: TopologyModels,
    params,
    radius: float | None,
    rings: int | None,
    align: str = "none",
    whole: PolyMesh | None = None,
    axis: int = 0,
    at: str = "zero",
) -> tuple[dict, Edit]:
    """The row of one stitch; ``whole``: the mesh the halves were cut from (``rejoin``),
    for the components and the far faces kept."""
    edit = stitch([a, b], models, params, align=align, radius_scale=radius, rings=rings)
    cut_a, cut_b = boundary_edges(a), boundary_edges(b)
    near = edit.junction.copy()  # the seam: junction vertices and the cut's boundary vertices
    near[np.r_[cut_a.reshape(-1), cut_b.reshape(-1) + a.num_vertices]] = True
    seam = boundary_edges(edit.mesh)
    seam = seam[near[seam[:, 0]] & near[seam[:, 1]]]
    cut = len(cut_a) + len(cut_b)
    naive_union = PolyMesh.from_polygons(
        edit.mesh.vertices, [*a.polygons(), *[p + a.num_vertices for p in b.polygons()]]
    )
    row = {
        "seam_components": components_touching(edit.mesh, near),
        "seam_boundary_edges": len(seam),
        "cut_boundary_edges": cut,
        "new_faces": int(edit.new.sum()),
        "filled_faces": int(edit.filled.sum()),
        "self_intersecting": self_intersecting_faces(edit.mesh),
        "self_intersecting_halves": self_intersecting_faces(naive_union),
        # the halves as the stitch sees them: repeated faces (double-sided sheets, which
        # pymeshlab counts as intersecting) dropped
        "self_intersecting_halves_unique": self_intersecting_faces(
            naive_union.without_repeated_faces()[0]
        ),
        "non_manifold_edges": non_manifold_edges(edit.mesh),
        "components": edge_components(edit.mesh),
    }
    if whole is not None:
        diag = float(np.linalg.norm(np.ptp(whole.vertices, axis=0)))
        row["whole_components"] = edge_components(whole)
        row["far_faces_kept"] = far_kept(a, b, edit.mesh, diag, axis, cut_value(whole, axis, at))
    return row, edit


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--meshes", type=Path, required=True, help="folder of dev meshes")
    ap.add_argument("--tflow", type=Path, default=ROOT / "build/tflow")
    ap.add_argument("--tvae", type=Path, default=ROOT / "build/tvae")
    ap.add_argument("--params", type=Path, default=ROOT / "params.yaml")
    ap.add_argument("--max-vertices", type=int, default=1100)
    ap.add_argument("--radius", type=float, default=None, help="junction radius / median edge")
    ap.add_argument("--rings", type=int, default=None, help="junction growth in edge rings")
    ap.add_argument("--no-close", action="store_true", help="edit.close.close_holes off")
    ap.add_argument("--align", default="none", help="stitch's --align (none: as cut)")
    ap.add_argument(
        "--edit", action="append", default=[], metavar="KEY=VALUE",
        help="override an edit param (repeatable; dotted below edit), e.g. --edit "
        "hold_together=off or --edit close.regrow_rounds=0",
    )  # fmt: skip
    ap.add_argument("--cut-axis", choices=list(AXES), default="x", help="the cut plane's normal")
    ap.add_argument("--cut-at", choices=["zero", "median"], default="zero",
                    help="the plane at 0 or at the vertices' median")  # fmt: skip
    ap.add_argument("--no-transform", action="store_true", help="stitching only")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--gallery", type=Path, default=None, help="PNG of the stitches")
    args = ap.parse_args()
    params = load_params(args.params)
    update: dict = {}
    for kv in args.edit:
        key, value = kv.split("=", 1)
        *outer, last = key.split(".")
        at = update
        for k in outer:
            at = at.setdefault(k, {})
        at[last] = value
    if args.no_close:
        update.setdefault("close", {})["close_holes"] = "false"
    if update:  # validated like params.yaml: a bad key or value fails here
        edit = type(params.edit).model_validate(deep_merge(params.edit.model_dump(), update))
        params = params.model_copy(update={"edit": edit})
    axis = AXES.index(args.cut_axis)
    models = load_topology_models(args.tflow, args.tvae)
    meshes = dev_meshes(args.meshes, args.max_vertices)
    names = list(meshes)
    rows: dict[str, list] = {"stitch": [], "transform": []}
    pictures: list[tuple[str, Edit]] = []
    for k, name in enumerate(names):
        m = meshes[name]
        other = meshes[names[(k + 1) % len(names)]]
        for mode, right in (("rejoin", m), ("swap", other)):
            r, edit = stitch_row(
                half(m, True, axis, args.cut_at), half(right, False, axis, args.cut_at),
                models, params, args.radius, args.rings, args.align,
                m if mode == "rejoin" else None, axis, args.cut_at,
            )  # fmt: skip
            rows["stitch"].append({"mesh": name, "mode": mode, **r})
            pct = 100 * r["seam_boundary_edges"] / max(r["cut_boundary_edges"], 1)
            pictures.append((f"{name[:24]} {mode}: {pct:.0f}% open", edit))
            print(json.dumps(rows["stitch"][-1]), flush=True)
        if args.no_transform:
            continue
        q = float(np.quantile(m.vertices[:, 0], 0.7))
        sel = select_vertices(f"box:{q},-1,-1,1,1,1", m.vertices)
        edit = transform_part(m, sel, models, params, rotate=(2, 30.0))
        rep = transform_report(m, edit, naive(m, sel, rotate=(2, 30.0)), transition_faces(m, sel))
        rows["transform"].append(
            {
                "mesh": name,
                "faces": m.num_faces,
                "filled_faces": int(edit.filled.sum()),
                **rep,
                "input_non_manifold_edges": non_manifold_edges(m),
                "non_manifold_edges": non_manifold_edges(edit.mesh),
            }  # fmt: skip
        )
        print(json.dumps(rows["transform"][-1]), flush=True)
    if args.gallery:
        args.gallery.parent.mkdir(parents=True, exist_ok=True)
        args.gallery.write_bytes(edits_png(pictures))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(rows, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
