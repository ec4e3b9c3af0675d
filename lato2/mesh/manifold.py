"""Edge-manifold repair on polygons: what `save_mesh` applies before it writes a mesh.

An artist's tool (Blender, Maya, a game engine) expects every edge to border at most two
faces and every vertex to sit on one fan of faces; face recovery can break both (a
spurious face across an edge that already has two, two sheets that touch at one vertex).
pymeshlab's repair filters work on triangles and would split the authored quads and
n-gons, so the repair works on `PolyMesh` directly, in numpy.

Rules, in the order they run (each one's why):
1. Repeated corners: a corner equal to the next one (a zero-length side) is collapsed;
   a polygon that still visits a vertex twice, or has under 3 corners, is removed. It is
   not a disk, so no fan or orientation is defined for it.
2. An edge of more than two polygons keeps the pair that agrees best and loses the rest
   (`removed_faces`); edges run in sorted order, each against the faces still kept. The
   pair is ranked by, in turn: not two copies of one polygon (a face and its reversed copy
   are a zero-volume fold); fewest sides between them not shared by exactly two of the
   polygons still kept (a spurious face is a flap with open sides, or crosses other edges
   of three or more polygons; a surface face is woven in); traversing the edge in opposite
   directions (already consistently oriented); the flattest join (largest normal
   agreement); lowest polygon indices. Not "largest two": the spurious faces of face recovery are often the
   large ones, spanning the inside. Faces are removed rather than the edge split, because
   a split would keep such a face as a loose flap on coincident vertices.
3. A vertex whose polygons form more than one fan (joined through shared edges) keeps its
   index for the fan of its first corner; each other fan gets a copy at the same position,
   appended after the input's vertices (`split_vertices`).
4. Orientation: within each component of polygons joined by edges, polygons are reversed
   (keeping their first corner, so the fan triangulation's apex stays) until neighbours
   traverse each shared edge in opposite directions, choosing of the two consistent
   orientations the one that reverses fewer polygons (`flipped_faces`).
5. A non-orientable component (a Moebius-like band: face recovery and hole fills can join
   two sheets with a half twist) has no consistent orientation: after the breadth-first
   choice from its first polygon, each edge whose two polygons still traverse it the same
   way loses the polygon that the search reached later (`unorientable_faces`), bow-ties
   that this leaves are split (rule 3) and rule 4 runs again, until every component is
   oriented. A cut along the conflict edges would keep the faces, but its path must run
   from rim to rim through vertices whose fans it splits; one polygon per conflict edge is
   the simple, bounded repair (each round removes at least one).

No vertex moves, and none is dropped: unused vertices stay, so the input's indices still
name the same points (callers count vertices against what they asked for) and the output is
in the input's frame. A mesh that needs none of this comes back as the same object.
Deterministic: every choice is by index, never by a random draw.
"""

from __future__ import annotations

import numpy as np

from lato2.mesh.polymesh import PolyMesh

COUNT_KEYS = (
    "collapsed_corners", "removed_faces", "split_vertices", "flipped_faces", "unorientable_faces"
)  # fmt: skip


def make_edge_manifold(mesh: PolyMesh) -> tuple[PolyMesh, dict[str, int]]:
    """``(mesh with no edge of more than two polygons, no multi-fan vertex and consistent
    orientation where possible, counts of each change)``; the rules in the module docstring."""
    out, counts, _ = manifold_sources(mesh)
    return out, counts


def manifold_sources(mesh: PolyMesh) -> tuple[PolyMesh, dict[str, int], np.ndarray]:
    """`make_edge_manifold`, plus ``[F']`` the input polygon of each output polygon (the
    kept ones keep their order): a per-polygon mark, such as editing's new faces, follows the
    repair through it."""
    counts = dict.fromkeys(COUNT_KEYS, 0)
    out, counts["collapsed_corners"], bad = _simple_polygons(mesh)
    out, alive = _drop_overshared(out)
    src = np.flatnonzero(~bad)[alive]
    counts["removed_faces"] = int(bad.sum() + (~alive).sum())
    out, counts["split_vertices"] = _split_fans(out)
    while True:  # rules 4 and 5
        out, flipped, conflict = _orient(out)
        counts["flipped_faces"] += flipped
        if not conflict.any():
            break
        counts["unorientable_faces"] += int(conflict.sum())
        src = src[~conflict]
        out = PolyMesh.from_polygons(
            out.vertices, [p for p, c in zip(out.polygons(), conflict, strict=True) if not c]
        )
        out, split = _split_fans(out)
        counts["split_vertices"] += split
    return (mesh if not any(counts.values()) else out), counts, src


# ------------------------------------------------------------------ shared with the report
def next_corner(face_size: np.ndarray) -> np.ndarray:
    """``[C]`` the flat index of each corner's successor in its polygon."""
    ends = np.cumsum(face_size)
    nxt = np.arange(int(ends[-1]) if len(ends) else 0) + 1
    nxt[ends - 1] = ends - face_size
    return nxt


def edge_groups(mesh: PolyMesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(order, start, count)``: the half-edges (corner k -> its successor) sorted by their
    undirected edge, zero-length ones left out; edge e holds ``order[start[e]:start[e] +
    count[e]]``, edges in sorted (i<j) order, each edge's half-edges by corner index."""
    he = mesh.half_edges()
    e = np.sort(he, axis=1)
    keep = np.flatnonzero(e[:, 0] != e[:, 1])
    key = e[keep, 0] * max(mesh.num_vertices, 1) + e[keep, 1]
    order = keep[np.argsort(key, kind="stable")]
    _, start, count = np.unique(np.sort(key), return_index=True, return_counts=True)
    return order, start, count


def chained_pairs(order: np.ndarray, start: np.ndarray, count: np.ndarray) -> np.ndarray:
    """``[P,2]`` half-edges of one edge, each with the next of that edge: links that join every
    polygon of an edge into one group (a chain, so an edge of k faces gives k - 1 links)."""
    if not len(order):
        return np.zeros((0, 2), np.int64)
    last = np.zeros(len(order), bool)
    last[start + count - 1] = True
    i = np.flatnonzero(~last)
    return np.stack([order[i], order[i + 1]], axis=1)


def corner_fans(mesh: PolyMesh, pairs: np.ndarray) -> np.ndarray:
    """``[C]`` a fan label per corner: corners of one vertex whose polygons are joined, around
    that vertex, through the half-edge ``pairs``. A vertex with corners of two labels is a
    bow-tie (non-manifold) vertex."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    fi = mesh.face_index
    nxt = next_corner(mesh.face_size)
    a, b = pairs[:, 0], pairs[:, 1]
    same = fi[a] == fi[b]  # both run a -> b: starts meet starts
    u = np.concatenate([a, nxt[a]])
    w = np.concatenate([np.where(same, b, nxt[b]), np.where(same, nxt[b], b)])
    n = fi.size
    g = coo_matrix((np.ones(len(u)), (u, w)), shape=(n, n))
    return connected_components(g, directed=False)[1]


# ------------------------------------------------------------------ the four rules
def _simple_polygons(mesh: PolyMesh) -> tuple[PolyMesh, int, np.ndarray]:
    """Rule 1: (mesh, corners collapsed, ``[F]`` the polygons removed)."""
    none = np.zeros(mesh.num_faces, bool)
    if not mesh.num_faces:
        return mesh, 0, none
    fi, fs = mesh.face_index, mesh.face_size
    face = np.repeat(np.arange(mesh.num_faces), fs)
    keep = fi != fi[next_corner(fs)]
    size = np.bincount(face[keep], minlength=mesh.num_faces)
    o = np.lexsort((fi[keep], face[keep]))
    kf, kv = face[keep][o], fi[keep][o]
    repeat = np.zeros(mesh.num_faces, bool)
    repeat[kf[1:][(kf[1:] == kf[:-1]) & (kv[1:] == kv[:-1])]] = True
    bad = repeat | (size < 3)
    collapsed = int((~keep & ~bad[face]).sum())
    if not collapsed and not bad.any():
        return mesh, 0, none
    keep &= ~bad[face]
    return PolyMesh(mesh.vertices, fi[keep], size[~bad]), collapsed, bad


def _drop_overshared(mesh: PolyMesh) -> tuple[PolyMesh, np.ndarray]:
    """Rule 2: (mesh, ``[F]`` the polygons kept)."""
    order, start, count = edge_groups(mesh)
    over = np.flatnonzero(count > 2)
    if not len(over):
        return mesh, np.ones(mesh.num_faces, bool)
    fi, off = mesh.face_index, mesh.face_offsets
    face = np.repeat(np.arange(mesh.num_faces), mesh.face_size)
    edge_of = np.full(fi.size, len(count), np.int64)  # zero-length sides: a dummy edge
    edge_of[order] = np.repeat(np.arange(len(count)), count)
    alive_count = np.append(count, 2)  # faces still kept per edge; the dummy never counts

    def loose(f: int) -> int:  # sides not shared by exactly two kept polygons
        return int((alive_count[edge_of[off[f] : off[f + 1]]] != 2).sum())

    _, sig = np.unique(
        np.array([str(sorted(p.tolist())) for p in mesh.polygons()]), return_inverse=True
    )
    normal = mesh.face_normals()
    alive = np.ones(mesh.num_faces, bool)
    for e in over:
        hs = order[start[e] : start[e] + count[e]]
        hs = hs[alive[face[hs]]]
        if len(hs) <= 2:
            continue
        best, best_score = None, None
        for i in range(len(hs)):
            for j in range(i + 1, len(hs)):
                f, g = int(face[hs[i]]), int(face[hs[j]])
                opposite = bool(fi[hs[i]] != fi[hs[j]])
                dot = float(normal[f] @ normal[g]) * (1.0 if opposite else -1.0)
                score = (sig[f] != sig[g], -(loose(f) + loose(g)), opposite, dot, -f, -g)
                if best_score is None or score > best_score:
                    best, best_score = (f, g), score
        for f in np.setdiff1d(face[hs], best):
            alive[f] = False
            alive_count[edge_of[off[f] : off[f + 1]]] -= 1
    kept = [p for p, a in zip(mesh.polygons(), alive, strict=True) if a]
    return PolyMesh.from_polygons(mesh.vertices, kept), alive


def _split_fans(mesh: PolyMesh) -> tuple[PolyMesh, int]:
    """Rule 3: (mesh, vertex copies added)."""
    if not mesh.num_faces:
        return mesh, 0
    label = corner_fans(mesh, chained_pairs(*edge_groups(mesh)))
    fi = mesh.face_index
    nlab = int(label.max()) + 1
    fan_vertex = np.zeros(nlab, np.int64)
    fan_vertex[label] = fi
    first = np.full(nlab, fi.size, np.int64)
    np.minimum.at(first, label, np.arange(fi.size))
    o = np.lexsort((first, fan_vertex))  # fans by vertex, then by first corner
    extra = np.zeros(nlab, bool)  # a fan that is not its vertex's first
    extra[o[1:]] = fan_vertex[o[1:]] == fan_vertex[o[:-1]]
    if not extra.any():
        return mesh, 0
    new_id = fan_vertex.copy()
    moved = o[extra[o]]
    new_id[moved] = mesh.num_vertices + np.arange(len(moved))
    verts = np.concatenate([mesh.vertices, mesh.vertices[fan_vertex[moved]]])
    return PolyMesh(verts, new_id[label], mesh.face_size), len(moved)


def _orient(mesh: PolyMesh) -> tuple[PolyMesh, int, np.ndarray]:
    """Rules 4 and 5: (mesh, polygons reversed, ``[F]`` the polygons that rule 5 removes:
    of each edge still traversed one way by both, the one reached later). Runs on edges of
    at most two polygons."""
    order, start, count = edge_groups(mesh)
    two = start[count == 2]
    none = np.zeros(mesh.num_faces, bool)
    if not len(two):
        return mesh, 0, none
    fi, fs = mesh.face_index, mesh.face_size
    face = np.repeat(np.arange(mesh.num_faces), fs)
    h1, h2 = order[two], order[two + 1]
    f, g = face[h1], face[h2]
    same = (fi[h1] == fi[h2]).astype(np.int8)  # 1: one of the two must be reversed
    if not same.any():
        return mesh, 0, none
    src = np.concatenate([f, g])
    dst = np.concatenate([g, f])
    par = np.concatenate([same, same])
    o = np.lexsort((dst, src))
    src, dst, par = src[o], dst[o], par[o]
    ptr = np.searchsorted(src, np.arange(mesh.num_faces + 1))
    flip = np.zeros(mesh.num_faces, np.int8)
    seen = np.zeros(mesh.num_faces, bool)
    reached = np.zeros(mesh.num_faces, np.int64)  # breadth-first visit order
    n_seen = 0
    for seed in range(mesh.num_faces):
        if seen[seed]:
            continue
        seen[seed] = True
        comp, k = [seed], 0
        while k < len(comp):
            u = comp[k]
            k += 1
            for t in range(ptr[u], ptr[u + 1]):
                v = dst[t]
                if not seen[v]:
                    seen[v] = True
                    flip[v] = flip[u] ^ par[t]
                    comp.append(v)
        reached[comp] = n_seen + np.arange(len(comp))
        n_seen += len(comp)
        if 2 * int(flip[comp].sum()) > len(comp):
            flip[comp] ^= 1
    conflict = none.copy()
    bad = (same ^ flip[f] ^ flip[g]).astype(bool)
    conflict[np.where(reached[f[bad]] > reached[g[bad]], f[bad], g[bad])] = True
    if not flip.any():
        return mesh, 0, conflict
    polys = [np.concatenate([p[:1], p[:0:-1]]) if r else p
             for p, r in zip(mesh.polygons(), flip, strict=True)]  # fmt: skip
    return PolyMesh.from_polygons(mesh.vertices, polys), int(flip.sum()), conflict
