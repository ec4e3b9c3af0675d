"""Mesh stitching: the union of several meshes, re-connected where they meet."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lato2.config import Params
from lato2.edit.merge import Edit, Models, regenerate
from lato2.edit.region import concat, face_vertex_any, polygons_of, stitch_junction
from lato2.mesh.normalize import bbox_transform
from lato2.mesh.polymesh import PolyMesh

ALIGNS = ("none", "bbox")


def align_meshes(meshes: Sequence[PolyMesh], align: str) -> list[PolyMesh]:
    """``none``: as given. ``bbox``: each scaled by its own bounding box to unit size and laid
    along +x, each box touching the previous one (so the parts meet at a face of the box)."""
    if align not in ALIGNS:
        raise ValueError(f"--align must be one of {', '.join(ALIGNS)}, got {align!r}")
    if align == "none":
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
    models: Models,
    params: Params,
    align: str = "none",
    keep_internal: bool = False,
    steps: int | None = None,
    seed: int | None = None,
    radius_scale: float | None = None,
    rings: int | None = None,
) -> Edit:
    """Stitch ``meshes`` (`region.stitch_junction` decides the junction; ``radius_scale``
    and ``rings`` default to ``params.edit``'s). By default the faces touching the junction
    are regenerated; ``keep_internal`` keeps every input face and adds only the new faces
    that bridge two inputs."""
    cfg = params.edit
    radius_scale = cfg.radius_scale if radius_scale is None else radius_scale
    rings = cfg.rings if rings is None else rings
    if len(meshes) < 2:
        raise ValueError("stitch needs at least two meshes")
    union, part = concat(align_meshes(meshes, align))
    junction = stitch_junction(union.vertices, part, union.edges(), radius_scale, rings)
    drop = np.zeros(union.num_faces, bool) if keep_internal else face_vertex_any(union, junction)
    kept = polygons_of(union, ~drop)
    bridge = part if keep_internal else None
    return regenerate(
        union.vertices, kept, junction, models, params, steps, seed, "stitch", bridge, part
    )
