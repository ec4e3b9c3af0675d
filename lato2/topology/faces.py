"""Edges -> polygon faces: the public entry point of ``lato2.topology``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lato2.config.topo import TopoConfig
from lato2.mesh.obj import save_obj
from lato2.mesh.polymesh import PolyMesh
from lato2.topology.cycles import chordless_quads, covered_triangles, triangles
from lato2.topology.graph import Graph, build_graph
from lato2.topology.holes import drop_holes, is_triangle_mesh
from lato2.topology.ngons import free_orbits
from lato2.topology.orient import corner_normals, orient
from lato2.topology.rotation import build_rotation
from lato2.topology.select import (
    Candidates,
    base_score,
    corner_slots,
    score,
    select,
    usage,
)

# A face needs this share of corners to be wedges.
MIN_WEDGE_FRACTION = 0.5
# Cycles below this wedge share are tried only after the gap faces.
SURE_WEDGE_FRACTION = 0.6
# Re-rank passes with vertex normals taken from the faces found.
REFINE_PASSES = 1
# Below this share of quads the mesh is a triangle mesh: outlines stay holes.
TRIANGLE_MESH_QUAD_SHARE = 0.05
# Gap-tracing passes (sure orbits first, then the rest).
GAP_PASSES = 6
# Gap faces' RMS distance to their plane / RMS edge length.
MAX_NGON_NONPLANARITY = 0.25
# Shortest gap orbit (after the tri/quad selection) kept.
MIN_GAP_SIDES = 3
# A gap orbit whose normal meets its neighbours' below this cosine is a rim.
GAP_FOLD_COS = -0.5


def fill_gaps(x: np.ndarray, g: Graph, chosen: Candidates, max_face_sides: int) -> Candidates:
    """Add the gap orbits (``free_orbits``): the sure ones first, pass after pass, since each
    face added removes gaps and so makes more vertices single-gap; then the rest at once."""
    for _ in range(GAP_PASSES):
        more, sure = free_orbits(
            x, g, chosen, max_face_sides, MAX_NGON_NONPLANARITY, MIN_GAP_SIDES, GAP_FOLD_COS
        )
        if not len(more):
            break
        take = sure if sure.any() else np.ones(len(more), bool)
        chosen = orient(Candidates.concat([chosen, more.subset(np.flatnonzero(take))]), x)
    return chosen


def recover_faces(
    vertices: np.ndarray,
    edges: np.ndarray,
    edge_prob: np.ndarray | None = None,
    max_face_sides: int = 4,
    cfg: TopoConfig | None = None,
) -> list[list[int]]:
    """Polygon faces of the graph ``(vertices, edges)``, consistently wound where possible.

    1. Candidates: 3-cycles (not the outline of a flattened fan) and chordless 4-cycles.
    2. Each scores by its share of corners that are wedges of a rotation system (+ edge
       probability, planarity); greedy selection keeps an edge in at most two faces and a
       wedge in at most one. Cycles with few wedge corners (``SURE_WEDGE_FRACTION``)
       wait until step 4.
    3. Gap faces: the free half-edges the wound faces leave close into orbits (``ngons``);
       simple, near-planar ones up to ``max_face_sides`` that do not fold over their
       neighbours become faces (n-gons, and triangles/quads the wedge test missed).
    4. The doubtful cycles of step 2 where they still fit, and step 3 again.
    5. In a triangle mesh (few quads), outlines made of triangle edges stay open (``holes``).

    ``edge_prob`` [E] (optional) ranks competing cycles, and an edge below
    ``cfg.weak_edge_prob`` is no chord and no rotation neighbour, so an improbable diagonal
    cannot split a quad. ``cfg.max_face_sides`` is the pipeline's setting; this function's
    own default of 4 gives triangles and quads only.
    """
    cfg = cfg or TopoConfig()
    if max_face_sides < 3:
        raise ValueError(f"max_face_sides must be >= 3, got {max_face_sides}")
    x = np.asarray(vertices, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"vertices must have shape [V,3], got {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("vertices must be finite")
    g = build_graph(len(x), edges, edge_prob)
    # Weak edges are no chords and no rotation neighbours; when every edge is weak, the
    # probabilities tell no edge from another, so the whole graph is used.
    weak_all = edge_prob is not None and not (g.prob >= cfg.weak_edge_prob).any()
    strong = (
        g.subgraph(g.prob >= cfg.weak_edge_prob) if edge_prob is not None and not weak_all else g
    )
    tri = triangles(g)
    blocks = [tri[~covered_triangles(x, g, tri)]]
    if max_face_sides >= 4:
        blocks.append(chordless_quads(g, strong))
    cands = Candidates.from_blocks(blocks)
    slots = corner_slots(g, strong, cands)
    ok = (slots.strong_a >= 0) & (slots.strong_b >= 0)
    lo = np.minimum(slots.strong_a[ok], slots.strong_b[ok])
    hi = np.maximum(slots.strong_a[ok], slots.strong_b[ok])
    key = np.unique(lo * len(strong.src) + hi)
    corners = np.stack([key // len(strong.src), key % len(strong.src)], 1)
    base = base_score(x, g, cands, slots)
    chosen, rot = Candidates.from_blocks([]), None
    for i in range(1 + REFINE_PASSES):
        normal = corner_normals(chosen, x) if i else None
        rot = build_rotation(x, strong, corners, normal, rot)
        sc = score(g, rot, cands, slots, base)
        chosen = orient(cands.subset(select(sc, g.num_edges, SURE_WEDGE_FRACTION)), x)
    tri_mesh = is_triangle_mesh(chosen, TRIANGLE_MESH_QUAD_SHARE)
    chosen = fill_gaps(x, strong, chosen, max_face_sides)
    # the doubtful cycles come last: only where neither a sure cycle nor a gap face fits
    late = select(sc, g.num_edges, MIN_WEDGE_FRACTION, SURE_WEDGE_FRACTION, *usage(g, chosen))
    if len(late):
        chosen = orient(Candidates.concat([chosen, cands.subset(late)]), x)
        chosen = fill_gaps(x, strong, chosen, max_face_sides)
    return (drop_holes(chosen, g.num_vertices) if tri_mesh else chosen).polygons()


def write_recovered(poly_path: str | Path, tri_path: str | Path, mesh: PolyMesh) -> PolyMesh:
    """Write a recovered polygon mesh as OBJ (quads kept) and its fan-triangulated copy,
    which is returned (polygon-blind tools want triangles)."""
    tris, _ = mesh.triangulate()
    tri = PolyMesh.from_triangles(mesh.vertices, tris)
    save_obj(poly_path, mesh)
    save_obj(tri_path, tri)
    return tri
