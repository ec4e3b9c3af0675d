"""Which fill faces of the hole closing to keep: those that leave the self-intersecting
face count as it was.

`lato2.topology.close` proposes each loop's minimum-area fill; a minimum-area fill of a long
twisted loop can cut through the surface, and a hole is the lesser defect, so a fill face is
taken only when it cuts nothing (pymeshlab's test, `lato2.mesh.intersect`). Generation
and editing both close through `lato2.topology.repair`, which calls this.
"""

from __future__ import annotations

import numpy as np

from lato2.mesh.intersect import self_intersecting_faces, self_intersecting_mask
from lato2.mesh.polymesh import PolyMesh
from lato2.topology.close import polygon_edge_keys

FILL_UNITS = ("loop", "triangle")


def clean_fills(
    vertices: np.ndarray,
    polygons: list[np.ndarray],
    loops: list[list[np.ndarray]],
    unit: str = "loop",
) -> list[np.ndarray]:
    """The loops' fill faces that leave the self-intersecting face count as it was.

    ``unit="loop"`` takes or refuses each loop's fill whole (largest loop first): a hole
    stays a hole or is closed. ``unit="triangle"`` keeps every triangle that cuts nothing
    (`prune_fills`): a long seam or gap whose minimum-area fill cuts the surface in one
    place still gets the rest of its band, which is what lowers the boundary edges of
    stitched seams and generated surfaces."""
    if unit not in FILL_UNITS:
        raise ValueError(f"fill unit must be one of {', '.join(FILL_UNITS)}, got {unit!r}")
    if not loops:
        return []
    if unit == "triangle":
        return prune_fills(vertices, polygons, [t for tris in loops for t in tris])
    # One pymeshlab pass with every fill in place first finds the fills that cut nothing:
    # those pass the one-at-a-time test whatever else is accepted, and no other fill's test
    # depends on them, so only the rest are tried one at a time.
    order = sorted(loops, key=len, reverse=True)
    every = PolyMesh.from_polygons(vertices, [*polygons, *(t for tris in order for t in tris)])
    hit = self_intersecting_mask(every)[len(polygons) :]
    ends = np.cumsum([len(tris) for tris in order])
    doubtful = [bool(hit[e - len(tris) : e].any()) for tris, e in zip(order, ends, strict=True)]
    base = (
        self_intersecting_faces(PolyMesh.from_polygons(vertices, polygons)) if any(doubtful) else 0
    )
    out: list[np.ndarray] = []
    for tris, doubt in zip(order, doubtful, strict=True):
        if doubt:
            mesh = PolyMesh.from_polygons(vertices, [*polygons, *out, *tris])
            if self_intersecting_faces(mesh) > base:
                continue
        out += tris
    return out


def prune_fills(
    vertices: np.ndarray, polygons: list[np.ndarray], fills: list[np.ndarray]
) -> list[np.ndarray]:
    """Of the fill faces ``fills``, those left when the ones that pymeshlab finds
    self-intersecting with everything in place are dropped, and then, repeatedly, every one
    that puts an edge in a third face or has free edges on at least half its sides (it would
    add as many boundary edges as it closes). Dropping only removes intersections, so one
    pymeshlab pass settles them all: the end has no fill face that cuts anything, and the
    original faces are hit as before. The rest is edge counting (a cascade can take many
    rounds: a fan whose first triangle goes frees the next)."""
    if not fills:
        return []
    n, k = len(vertices), len(polygons)
    mesh = PolyMesh.from_polygons(vertices, [*polygons, *fills])
    hit = self_intersecting_mask(mesh)[k:]
    fills = [t for t, b in zip(fills, hit, strict=True) if not b]
    base_keys, base_counts = np.unique(polygon_edge_keys(polygons, n), return_counts=True)
    while fills:
        fm = PolyMesh.from_polygons(vertices, fills)
        key = polygon_edge_keys(fills, n)  # in the order of fm's half-edges
        _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
        at = np.clip(np.searchsorted(base_keys, key), 0, max(len(base_keys) - 1, 0))
        old = np.where(base_keys[at] == key, base_counts[at], 0) if len(base_keys) else 0
        use, off = counts[inv] + old, fm.face_offsets[:-1]
        free = np.add.reduceat((use == 1).astype(np.int64), off)
        bad = (np.maximum.reduceat(use, off) > 2) | (2 * free >= fm.face_size)
        if not bad.any():
            return fills
        fills = [t for t, b in zip(fills, bad, strict=True) if not b]
    return []
