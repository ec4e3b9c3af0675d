"""The hole closing of a surface, as one config says (`lato2.config.close.CloseConfig`).

Generation (`lato2.generate.refine.close_surface`, after the T-Flow's faces) and editing
(`lato2.edit.merge.regenerate`, after the regenerated junction) both end with `repair`, then
`lato2.topology.fans.centre_fans`. It is geometry alone (no model), so it sits below both;
generation's closing then loads nothing of editing.
"""

from __future__ import annotations

import numpy as np

from lato2.config.close import CloseConfig
from lato2.mesh.intersect import self_intersecting_mask
from lato2.mesh.polymesh import PolyMesh
from lato2.topology.close import boundary_loops, close_holes, holes_only
from lato2.topology.fill import clean_fills


def repair(
    vertices: np.ndarray,
    kept: list[np.ndarray],
    new: list[np.ndarray],
    region: np.ndarray,
    parts: np.ndarray | None,
    cfg: CloseConfig,
    quads: bool = True,
    open_at: np.ndarray | None = None,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The ``new`` faces that stay and the fill triangles, for a mesh of ``kept`` faces
    (never touched) and ``new`` ones (generated), closed as ``cfg`` says (the caller checks
    ``cfg.close_holes``): first, with ``cfg.drop_self_intersecting``, the new faces that cut
    any face are dropped (two generated faces that cross are both wrong at least in part,
    and their place is a hole like any other); then the boundary loops of at most
    ``cfg.max_hole_edges`` edges that touch ``region`` are closed (`close_holes`, across
    ``parts``, bridged with ``cfg.bridge``, 4-edge holes among quads as quads with
    ``quads``: no config has it, since both users want it; only scripts/close_ablation.py
    turns it off) and cleaned (`clean_fills`, per ``cfg.fill_unit``). Editing and
    generation both end with it.

    ``cfg.regrow_rounds`` rounds then reopen the holes that are still open: a hole stays
    open when every fill of it cuts a face next to it (a fold or flap of generated faces
    lies over it), so the new and fill faces on its rim that its fill would cut are dropped
    and the larger hole is closed again. Only those faces go, not the whole rim: dropping
    every face around a hole (an earlier version) let the fills cut across the shape.

    With ``parts`` and ``cfg.refill_plain``, each closing ends with a second, plain fill (no
    preference across parts, no quads) of the loops that are still open: the preferred
    band or quad of a loop can cut a face where its plain triangulation cuts nothing.
    Most of the stitched dev seams' last open loops were such (docs/experiments.md, "The
    stitching rules, one at a time"). Without ``parts`` (generation) ``cfg.bridge`` and
    ``cfg.refill_plain`` do nothing.

    ``open_at`` (a mask per vertex, or None): the vertices on the condition's own boundary
    (generation: `lato2.topology.point_boundary`). A loop with at least
    ``cfg.open_rim_share`` of its vertices on it is an open sheet's rim: it is never filled,
    and never reopened by a regrow round (`lato2.topology.close.holes_only`). None (editing,
    and a condition whose boundary nobody estimated) closes every loop as before."""
    max_hole_edges, fill_unit = cfg.max_hole_edges, cfg.fill_unit
    rims = {"open_at": open_at, "open_share": cfg.open_rim_share}
    if cfg.drop_self_intersecting and new:
        hit = self_intersecting_mask(PolyMesh.from_polygons(vertices, [*kept, *new]))[len(kept) :]
        new = [p for p, h in zip(new, hit, strict=True) if not h]

    def close(faces: list[np.ndarray]) -> list[np.ndarray]:
        loops = close_holes(
            vertices, faces, region, parts, max_hole_edges, cfg.bridge, quads, **rims
        )
        out = clean_fills(vertices, faces, loops, fill_unit)
        if parts is not None and cfg.refill_plain:  # what the fills across parts left open
            every = [*faces, *out]
            loops = close_holes(vertices, every, region, None, max_hole_edges, False, False, **rims)
            out += clean_fills(vertices, every, loops, fill_unit)
        return out

    def blocking(faces: list[np.ndarray]) -> np.ndarray:
        """``[len(faces)]``: the ``faces`` (never ``kept``) with a corner on an open loop that
        the loop's fill, put in place, makes self-intersecting (pymeshlab's test)."""
        every = [*kept, *faces]
        out = np.zeros(len(faces), bool)
        loops = [lp for lp in boundary_loops(every) if len(lp) <= max_hole_edges]
        loops = holes_only([lp for lp in loops if region[lp].any()], open_at, cfg.open_rim_share)
        if not loops:
            return out
        fills = close_holes(vertices, every, region, parts, max_hole_edges, False, quads, **rims)
        tris = [t for f in fills for t in f]
        if not tris:
            return out
        hit = self_intersecting_mask(PolyMesh.from_polygons(vertices, [*every, *tris]))
        rim = np.zeros(len(vertices), bool)
        rim[np.concatenate(loops)] = True
        on_rim = np.array([bool(rim[p].any()) for p in faces], bool)
        return hit[len(kept) : len(every)] & on_rim

    fill = close([*kept, *new])
    for _ in range(cfg.regrow_rounds):
        drop = blocking([*new, *fill])
        if not drop.any():
            break
        m = len(new)
        new = [p for p, d in zip(new, drop[:m], strict=True) if not d]
        fill = [p for p, d in zip(fill, drop[m:], strict=True) if not d]
        fill += close([*kept, *new, *fill])
    return new, fill
