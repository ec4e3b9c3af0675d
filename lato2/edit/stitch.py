"""Mesh stitching: the union of several meshes, re-connected where they meet.

Placement (``align``): ``none`` takes the inputs where they are; ``bbox`` lays them side by
side; ``auto`` (the default) keeps them in place when they touch or their rims face each
other (`in_place`), side by side otherwise. Inputs stitched in place keep every face they
have (``edit.in_place_keep``): only faces that bridge two inputs are added, and the closing
joins two inputs' loops into one band before it fills (``close.bridge``), so a mesh cut in
two and stitched back keeps every face away from the cut exactly, in one piece. Last, the new faces are
made edge-manifold against the kept ones (`merge.seam_manifold`: no new face on an edge of
two faces, none that makes a bow-tie, each oriented as its kept neighbours), so that the
writer's repair leaves the kept faces alone."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from lato2.config import Params
from lato2.edit.merge import Edit, regenerate
from lato2.edit.quality import boundary_edges, components_touching
from lato2.edit.region import (
    concat,
    face_vertex_any,
    facing_rims,
    hold_together,
    polygons_of,
    stitch_junction,
)
from lato2.mesh.normalize import bbox_transform
from lato2.mesh.polymesh import PolyMesh
from lato2.tflow.connect import TopologyModels

ALIGNS = ("auto", "none", "bbox")


def in_place(meshes: Sequence[PolyMesh], rim_gap: float, radius_scale: float) -> bool:
    """``auto``'s test: do the inputs, as given, touch (a vertex within ``radius_scale`` x
    the union's median edge of another input's) or have rims that face each other
    (`facing_rims`)? Both are the junction rule's seeds (`stitch_junction`, no rings)."""
    union, part = concat(list(meshes))
    rims = facing_rims(union.vertices, union.polygons(), part, rim_gap)
    return bool(stitch_junction(union.vertices, part, union.edges(), radius_scale, 0, rims).any())


def resolve_align(meshes: Sequence[PolyMesh], align: str, params: Params) -> str:
    """``none`` or ``bbox``: ``auto`` resolved by `in_place`."""
    if align not in ALIGNS:
        raise ValueError(f"--align must be one of {', '.join(ALIGNS)}, got {align!r}")
    if align != "auto":
        return align
    cfg = params.edit
    return "none" if in_place(meshes, cfg.rim_gap, cfg.radius_scale) else "bbox"


def align_meshes(meshes: Sequence[PolyMesh], align: str) -> list[PolyMesh]:
    """``none`` (or ``auto``, resolved by the caller): as given. ``bbox``: each scaled by its own bounding box to unit size and laid
    along +x, each box touching the previous one (so the parts meet at a face of the box)."""
    if align not in ALIGNS:
        raise ValueError(f"--align must be one of {', '.join(ALIGNS)}, got {align!r}")
    if align in ("none", "auto"):
        return list(meshes)
    out, x = [], 0.0
    for k, m in enumerate(meshes):
        centre, scale = bbox_transform(m.vertices, f"input {k + 1}")
        v = (m.vertices - centre) / scale
        v[:, 0] += x - v[:, 0].min()
        x = float(v[:, 0].max())
        out.append(m.with_vertices(v))
    return out


def stitch(
    meshes: Sequence[PolyMesh],
    models: TopologyModels,
    params: Params,
    align: str = "auto",
    keep_internal: bool = False,
    steps: int | None = None,
    seed: int | None = None,
    radius_scale: float | None = None,
    rings: int | None = None,
) -> Edit:
    """Stitch ``meshes`` (`region.stitch_junction` decides the junction; ``radius_scale``
    and ``rings`` default to ``params.edit``'s). By default the faces touching the junction
    are regenerated; ``keep_internal`` (and, with ``edit.in_place_keep``, any stitch in
    place: ``align`` ``none``, or ``auto`` resolved to it) keeps every input face and adds
    only the new faces that bridge two inputs.

    With ``edit.hold_together: retry``, a stitch that leaves more than one component at the
    junction (a thin part of an input whose only faces to the rest were regenerated, and
    whose new faces attach to it alone) is run again with those faces kept
    (`region.hold_together`), and the better of the two by `seam_score` is returned.
    Holding them every time (``always``) blocks some fills: on the dev set it left more
    seam edges open (docs/experiments.md, "The stitching rules, one at a time")."""
    cfg = params.edit
    radius_scale = cfg.radius_scale if radius_scale is None else radius_scale
    rings = cfg.rings if rings is None else rings
    if len(meshes) < 2:
        raise ValueError("stitch needs at least two meshes")
    align = resolve_align(meshes, align, params)
    if align == "none" and cfg.in_place_keep:
        keep_internal = True  # and the closing bridges two inputs' loops: capping each
        # half's rim on its own closes the seam but leaves the halves apart
        close = cfg.close.model_copy(update={"bridge": True})
        params = params.model_copy(update={"edit": cfg.model_copy(update={"close": close})})
        cfg = params.edit
    union, part = concat(align_meshes(meshes, align))
    repeated = 0
    if cfg.drop_repeated_faces:
        union, repeated = union.without_repeated_faces()
    rims = facing_rims(union.vertices, union.polygons(), part, cfg.rim_gap)
    junction = stitch_junction(union.vertices, part, union.edges(), radius_scale, rings, rims)
    drop = np.zeros(union.num_faces, bool) if keep_internal else face_vertex_any(union, junction)
    bridge = part if keep_internal else None

    def run(drop: np.ndarray) -> Edit:
        edit = regenerate(
            union.vertices, polygons_of(union, ~drop), junction, models, params, steps, seed,
            "stitch", bridge, part, polygons_of(union, drop),
        )  # fmt: skip
        return replace(edit, repeated=repeated)

    if cfg.hold_together == "always":
        return run(hold_together(union, drop))
    first = run(drop)
    if cfg.hold_together == "off" or seam_score(first)[0] <= 1:
        return first
    held = hold_together(union, drop)  # only for a stitch that came out in pieces
    if not (held != drop).any():
        return first
    second = run(held)
    return second if seam_score(second) < seam_score(first) else first


def seam_score(edit: Edit) -> tuple[int, int]:
    """(components that hold a junction vertex, boundary edges with a junction end): how
    far a stitch is from one closed piece at the seam, for choosing between two tries."""
    seam = boundary_edges(edit.mesh)
    open_edges = int((edit.junction[seam[:, 0]] | edit.junction[seam[:, 1]]).sum())
    return components_touching(edit.mesh, edit.junction), open_edges
