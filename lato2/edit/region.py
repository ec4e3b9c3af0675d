"""Which vertices and faces an edit regenerates: the junction (stitching) and the transition
region (part transformation).

Stitching rule: a vertex of one input is a junction vertex when a vertex of another input
lies within ``radius_scale`` x the union's median edge length of it, or when it lies on an
open rim of its input that faces a rim of another input (`facing_rims`: the halves of two
different cut meshes do not match, and their rims can lie several edges apart); the region
then grows by ``rings`` edge rings inside its own input, so the regenerated band is wide
enough for faces to bridge the gap. The faces of each input that touch a junction vertex
are dropped (unless ``--keep-internal``) and the junction is re-connected by the T-Flow;
`hold_together` can keep the few of them that alone hold a thin part of an input on.

Transformation rule (the issue's): the transition faces are those that join a moved and an
unmoved vertex; their corners are the junction vertices. Every other face is kept verbatim.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from lato2.edit.quality import face_components
from lato2.mesh.polymesh import PolyMesh
from lato2.topology.close import boundary_loops


def median_edge_length(vertices: np.ndarray, edges: np.ndarray) -> float:
    """The median polygon edge length (0 for no edges): the mesh's own unit of distance."""
    if not len(edges):
        return 0.0
    return float(np.median(np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)))


def grow_rings(mask: np.ndarray, edges: np.ndarray, rings: int) -> np.ndarray:
    """``mask`` grown by ``rings`` steps along ``edges [E,2]``."""
    out = np.asarray(mask, bool).copy()
    for _ in range(rings):
        hit = out[edges[:, 0]] | out[edges[:, 1]]
        out[edges[hit].reshape(-1)] = True
    return out


def facing_rims(
    vertices: np.ndarray, polygons: Sequence[np.ndarray], part: np.ndarray, gap_scale: float
) -> np.ndarray:
    """``[V]`` bool: the vertices of the open boundary loops (rims) of each input that face a
    rim of another input, i.e. the two loops come within ``gap_scale`` x the smaller loop's
    diameter (its bounding box's largest side) of each other.

    Why: the halves of two different cut meshes do not match, so their rims can lie several
    edges apart and no vertex comes within the junction radius; the seam then stays wholly
    open. Measured against the rims' own size, the rule still leaves inputs placed far apart
    (or closed ones, which have no rims) alone."""
    v, part = np.asarray(vertices, np.float64), np.asarray(part)
    out = np.zeros(len(v), bool)
    loops = boundary_loops(polygons)
    if gap_scale <= 0 or len(loops) < 2:
        return out
    owner = [int(part[lp[0]]) for lp in loops]
    diam = [float(np.ptp(v[lp], axis=0).max()) for lp in loops]
    trees = [cKDTree(v[lp]) for lp in loops]
    for a in range(len(loops)):
        for b in range(a + 1, len(loops)):
            if owner[a] == owner[b]:
                continue
            gap = float(trees[b].query(v[loops[a]], k=1)[0].min())
            if gap <= gap_scale * min(diam[a], diam[b]):
                out[loops[a]] = out[loops[b]] = True
    return out


def stitch_junction(
    vertices: np.ndarray,
    part: np.ndarray,
    edges: np.ndarray,
    radius_scale: float = 2.0,
    rings: int = 1,
    rims: np.ndarray | None = None,
) -> np.ndarray:
    """``[V]`` bool junction of a union of parts (``part [V]`` the input of each vertex,
    ``edges`` the union of the inputs' own edges; ``rims``: more seed vertices, the facing
    rims); see the module docstring."""
    v, part = np.asarray(vertices, np.float64), np.asarray(part)
    radius = radius_scale * median_edge_length(v, edges)
    seed = np.zeros(len(v), bool) if rims is None else np.asarray(rims, bool).copy()
    for p in np.unique(part):
        mine, other = part == p, part != p
        if not other.any():
            continue
        dist, _ = cKDTree(v[other]).query(v[mine], k=1)
        seed[np.flatnonzero(mine)[dist <= radius]] = True
    return grow_rings(seed, edges, rings)


def hold_together(mesh: PolyMesh, drop: np.ndarray) -> np.ndarray:
    """``drop [F]`` less the dropped faces that keep each connected piece of ``mesh`` in one
    piece: while a piece's kept faces fall apart, the shortest strip of its dropped faces
    (`_shortest_chain`) from its smallest kept part to another kept part is kept.

    Why: the junction can hold the only faces between a thin part and the rest (an antler at
    the head of a cut low-poly animal); the regenerated faces then attach to the thin part
    alone, and the stitched mesh falls apart. An input's own faces are the better join."""
    drop = np.asarray(drop, bool).copy()
    if not drop.any():
        return drop
    polys = mesh.polygons()
    by_vertex: list[list[int]] = [[] for _ in range(mesh.num_vertices)]
    for f, p in enumerate(polys):
        for u in p.tolist():
            by_vertex[u].append(f)

    def face_labels(mask: np.ndarray) -> np.ndarray:
        """Component of each face in ``mask`` over shared vertices, named by its first face
        (-1 outside the mask)."""
        idx = np.flatnonzero(mask)
        comp = face_components(mesh.num_vertices, [polys[f] for f in idx])
        first = np.full(len(idx), len(polys))
        np.minimum.at(first, comp, idx)
        label = np.full(len(polys), -1)
        label[idx] = first[comp]
        return label

    piece = face_labels(np.ones(len(polys), bool))
    while True:
        label = face_labels(~drop)
        joined = False
        for pc in np.unique(piece):
            parts, sizes = np.unique(label[(piece == pc) & ~drop], return_counts=True)
            if len(parts) < 2:
                continue
            start = parts[np.argmin(sizes)]
            chain = _shortest_chain(polys, by_vertex, label, drop, start)
            if chain:
                drop[chain] = False
                joined = True
                break
        if not joined:
            return drop


def _shortest_chain(
    polys: list[np.ndarray], by_vertex: list[list[int]], label: np.ndarray, drop: np.ndarray,
    start: int,
) -> list[int]:  # fmt: skip
    """Breadth-first from the kept faces labelled ``start`` over dropped faces that share an
    edge (a strip of surface, not a chain of faces touching at corners) to a kept face of
    another label: the dropped faces on the way (empty if there is none)."""
    prev = {int(f): -1 for f in np.flatnonzero(label == start)}
    frontier = list(prev)
    while frontier:
        nxt = []
        for f in frontier:
            shared: dict[int, int] = {}
            for u in polys[f].tolist():
                for g in by_vertex[u]:
                    shared[g] = shared.get(g, 0) + 1
            for g, corners in shared.items():
                if g in prev or corners < 2:
                    continue
                if not drop[g] and label[g] != start:
                    out, h = [], f
                    while h >= 0 and drop[h]:
                        out.append(h)
                        h = prev[h]
                    return out
                if drop[g]:
                    prev[g] = f
                    nxt.append(g)
        frontier = nxt
    return []


def face_vertex_any(mesh: PolyMesh, mask: np.ndarray) -> np.ndarray:
    """``[F]`` bool: the polygon has a corner in the vertex ``mask``."""
    hit = np.asarray(mask, bool)[mesh.face_index].astype(np.int64)
    return np.add.reduceat(hit, mesh.face_offsets[:-1]) > 0 if mesh.num_faces else hit[:0] > 0


def transition_faces(mesh: PolyMesh, moved: np.ndarray) -> np.ndarray:
    """``[F]`` bool: the faces with both a moved and an unmoved corner."""
    return face_vertex_any(mesh, moved) & face_vertex_any(mesh, ~np.asarray(moved, bool))


def face_corners(mesh: PolyMesh, faces: np.ndarray) -> np.ndarray:
    """``[V]`` bool: the corners of the polygons in the face mask ``faces``."""
    out = np.zeros(mesh.num_vertices, bool)
    out[mesh.face_index[np.repeat(np.asarray(faces, bool), mesh.face_size)]] = True
    return out


def polygons_of(mesh: PolyMesh, faces: np.ndarray) -> list[np.ndarray]:
    """The polygons in the face mask ``faces``, in order."""
    return [p for p, keep in zip(mesh.polygons(), np.asarray(faces, bool), strict=True) if keep]


def concat(meshes: Sequence[PolyMesh]) -> tuple[PolyMesh, np.ndarray]:
    """One mesh of disjoint copies, and ``part [V]``: which input each vertex came from."""
    offs = np.cumsum([0, *[m.num_vertices for m in meshes]])
    v = np.concatenate([m.vertices for m in meshes])
    fi = np.concatenate([m.face_index + o for m, o in zip(meshes, offs[:-1], strict=True)])
    fs = np.concatenate([m.face_size for m in meshes])
    part = np.repeat(np.arange(len(meshes)), [m.num_vertices for m in meshes])
    return PolyMesh(v, fi, fs), part
