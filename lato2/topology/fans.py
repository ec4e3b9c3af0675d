"""Centre fans: the holes the closing leaves, closed from a new vertex at each centroid.

The last step of the hole closing in generation and editing alike (``close.centre_fill``),
after `lato2.topology.repair`; the only vertices a closing adds.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lato2.mesh.intersect import self_intersecting_mask
from lato2.mesh.polymesh import PolyMesh
from lato2.metrics.sampling import triangle_frames
from lato2.topology.close import boundary_loops, holes_only


def centre_fans(
    vertices: np.ndarray,
    faces: list[np.ndarray],
    region: np.ndarray,
    max_hole_edges: int,
    open_at: np.ndarray | None = None,
    open_share: float = 0.5,
    place: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """New vertices ``[M,3]`` and the triangles that close the holes still open after
    `repair`, one fan from a new vertex at each hole's centroid (a Steiner point).

    Why: a hole whose every triangulation needs a diagonal that is already an edge of the
    mesh (it would put that edge in a third face) cannot be closed from its own corners;
    on stitched dev seams many of the loops left open are such (docs/experiments.md,
    "Centre fans"). A fan from a new vertex adds only new edges. Loops of
    4 to ``max_hole_edges`` edges that touch ``region`` are tried (a 3-loop's fan is its own
    triangle, split); a fan is taken whole, and only when none of
    its triangles cuts a face (pymeshlab's test, with every fan in place: a fan that cuts
    another fan is refused with it) or is degenerate. Fans are wound against their loop, as
    every fill is. The new vertices are numbered from ``len(vertices)`` in loop order.
    The rims that ``open_at`` marks (an open sheet's boundary, `holes_only`) get no fan.
    ``place`` moves the centroids ``[M,3]`` before the test (generation puts them on its
    condition's surface), so a kept fan cuts nothing where its centre really is."""
    v = np.asarray(vertices, np.float64)
    n = len(v)
    loops = [  # simple loops (`boundary_loops`): a fan never repeats an edge
        lp for lp in boundary_loops(faces) if 4 <= len(lp) <= max_hole_edges and region[lp].any()
    ]
    loops = holes_only(loops, open_at, open_share)
    if not loops:
        return np.zeros((0, 3)), []
    centres = np.array([v[lp].mean(0) for lp in loops])
    if place is not None:
        centres = np.asarray(place(centres), np.float64)
    fans = [
        np.stack([np.roll(lp, -1), lp, np.full(len(lp), n + k)], 1) for k, lp in enumerate(loops)
    ]
    x = np.r_[v, centres]
    tris = np.concatenate(fans)
    area, _ = triangle_frames(x, tris)
    scale = max(float(np.ptp(v, axis=0).max()), 1e-12)
    hit = self_intersecting_mask(PolyMesh.from_polygons(x, [*faces, *tris]))[len(faces) :]
    bad = hit | (area <= 1e-12 * scale * scale)
    ends = np.cumsum([len(f) for f in fans])
    ok = [not bad[e - len(f) : e].any() for f, e in zip(fans, ends, strict=True)]
    keep = np.flatnonzero(ok)
    out = [t for k in keep for t in fans[k]]
    # renumber the kept fans' centres densely after the input vertices
    remap = np.full(n + len(loops), -1)
    remap[:n] = np.arange(n)
    remap[n + keep] = n + np.arange(len(keep))
    return centres[keep], [remap[t] for t in out]
