"""Edges -> polygon faces: the public entry point of ``lato2.topology``."""

from __future__ import annotations

import numpy as np

from lato2.config.topo import TopoConfig
from lato2.topology.cycles import chordless_quads, triangles
from lato2.topology.graph import build_graph
from lato2.topology.ngons import trace_ngons
from lato2.topology.orient import corner_normals, orient
from lato2.topology.rotation import build_rotation, corner_key
from lato2.topology.select import Candidates, base_score, score, select


def recover_candidates(
    vertices: np.ndarray,
    edges: np.ndarray,
    edge_prob: np.ndarray | None = None,
    max_face_sides: int = 4,
    cfg: TopoConfig | None = None,
) -> Candidates:
    """Selected, oriented faces as flat ``Candidates`` (see ``recover_faces``)."""
    cfg = cfg or TopoConfig()
    if max_face_sides < 3:
        raise ValueError(f"max_face_sides must be >= 3, got {max_face_sides}")
    x = np.asarray(vertices, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"vertices must have shape [V,3], got {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("vertices must be finite")
    g = build_graph(len(x), edges, edge_prob)
    strong = g.subgraph(g.prob >= cfg.weak_edge_prob) if edge_prob is not None else g
    blocks = [triangles(g)]
    if max_face_sides >= 4:
        blocks.append(chordless_quads(g, strong))
    cands = Candidates.from_blocks(blocks)
    prv, nxt = cands.neighbours()
    sa, sb = strong.slot(cands.verts, prv), strong.slot(cands.verts, nxt)
    ok = (sa >= 0) & (sb >= 0)
    corners = np.unique(corner_key(sa[ok], sb[ok], len(strong.src)))
    normal, rot = None, None
    base = base_score(x, g, cands)
    for _ in range(1 + cfg.refine_passes):
        rot = build_rotation(x, strong, corners, normal, rot)
        sc = score(x, g, strong, rot, cands, base)
        tiers = np.unique(sc.wedge_frac)[::-1]
        chosen = orient(cands.subset(select(sc, g.num_edges, cfg.min_wedge_fraction, tiers)), x)
        normal = corner_normals(chosen, x)
    if max_face_sides >= 5:
        ngons = trace_ngons(x, strong, rot, chosen, max_face_sides, cfg.max_ngon_nonplanarity)
        chosen = orient(Candidates.concat([chosen, ngons]), x)
    return chosen


def recover_faces(
    vertices: np.ndarray,
    edges: np.ndarray,
    edge_prob: np.ndarray | None = None,
    max_face_sides: int = 4,
) -> list[list[int]]:
    """Polygon faces of the graph ``(vertices, edges)``, consistently wound where possible.

    Triangles are 3-cycles, quads chordless 4-cycles; ``edge_prob`` [E] (optional) ranks
    competing cycles and lets an improbable diagonal be ignored as a chord.
    """
    return recover_candidates(vertices, edges, edge_prob, max_face_sides).polygons()
