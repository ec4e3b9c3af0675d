"""Edge flips that turn a generated surface's triangles toward the condition's surface.

Two triangles that share an edge span a quad, and the quad has two diagonals. Where the
T-Flow picks the one whose triangles lean away from the surface (a ridge across a flat
patch, a crease that cuts a rounded one), the other diagonal gives faces closer to it. A
flip keeps every vertex and every face count, so unlike dropping such faces it costs no
vertex of the requested N (dropping them with a strict `generate.min_normal_agreement` leaves
many of the dev set's vertices on no face; docs/experiments.md, the normal-agreement filter).

A flip is taken when it raises the two faces' mean `normal_agreement` with the condition's
normals, keeps both new normals on the side of the old pair's (no fold), and creates no
edge that exists already; the flips whose faces then cut another face (pymeshlab's test)
are undone. Each pass flips a triangle at most once, best gain first. Quads and n-gons are
left as they are.

Generation's last closing step (`lato2.generate.refine.close_surface`); it is geometry of a
mesh and a point cloud with normals, so it sits in the topology layer beside the closing.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from lato2.mesh.intersect import self_intersecting_mask
from lato2.mesh.polymesh import PolyMesh
from lato2.topology.close import edge_keys, polygon_edge_keys


def agreement_at(
    centroids: np.ndarray, face_normals: np.ndarray, tree: cKDTree, normals: np.ndarray, k: int
) -> np.ndarray:
    """``[F]`` mean |cos| between each face's unit normal and the unit ``normals`` of the
    ``k`` condition points (in ``tree``) nearest its centroid: the score both the flips and
    `lato2.generate.refine.normal_agreement` use."""
    _, idx = tree.query(centroids, k=k)
    idx = np.asarray(idx).reshape(len(centroids), k)
    return np.abs(np.einsum("fc,fkc->fk", face_normals, normals[idx])).mean(1)


def _agreement(v: np.ndarray, t: np.ndarray, tree: cKDTree, normals: np.ndarray, k: int):
    """`agreement_at` of the triangles ``t [T,3]``."""
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-15)
    return agreement_at((a + b + c) / 3.0, n, tree, normals, k)


def _candidates(t: np.ndarray, other_keys: np.ndarray, n: int) -> np.ndarray:
    """``[C,6]`` rows ``(x, y, p, a, b, q)``: triangles x = (a, b, p) and y = (b, a, q) share
    edge a-b (wound against each other: one orientation), which no other face has; the
    flip gives (p, a, q) and (p, q, b)."""
    key = polygon_edge_keys(list(t), n)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    uniq, count = np.unique(key, return_counts=True)
    twice = uniq[count == 2]
    first = np.flatnonzero(ks[1:] == ks[:-1])
    first = first[np.isin(ks[first], twice) & ~np.isin(ks[first], other_keys)]
    h1, h2 = order[first], order[first + 1]
    x, i, y, j = h1 // 3, h1 % 3, h2 // 3, h2 % 3
    a, b, p = t[x, i], t[x, (i + 1) % 3], t[x, (i + 2) % 3]
    r0, r1, q = t[y, j], t[y, (j + 1) % 3], t[y, (j + 2) % 3]
    ok = (r0 == b) & (r1 == a) & (p != q)
    return np.stack([x, y, p, a, b, q], 1)[ok]


def normal_flips(
    mesh: PolyMesh, points: np.ndarray, normals: np.ndarray, k: int = 8, passes: int = 4
) -> PolyMesh:
    """``mesh`` with its triangle pairs flipped toward the condition ``points``' unit
    ``normals`` (module docstring), at most ``passes`` passes; the same vertices, the same
    number of faces in the same order. Deterministic."""
    polys = [np.asarray(q, np.int64) for q in mesh.polygons()]
    is_tri = np.array([len(q) == 3 for q in polys], bool)
    if passes <= 0 or is_tri.sum() < 2 or not len(points):
        return mesh
    v, n = mesh.vertices, mesh.num_vertices
    tree, k = cKDTree(points), min(k, len(points))
    t = np.array([q for q, b in zip(polys, is_tri, strict=True) if b], np.int64)
    rest = [q for q, b in zip(polys, is_tri, strict=True) if not b]
    other = edge_keys(rest, n)
    for _ in range(passes):
        c = _candidates(t, other, n)
        if not len(c):
            break
        x, y, p, a, b, q = c.T
        t1, t2 = np.stack([p, a, q], 1), np.stack([p, q, b], 1)
        cur = _agreement(v, t, tree, normals, k)
        gain = (_agreement(v, t1, tree, normals, k) + _agreement(v, t2, tree, normals, k)) / 2
        gain -= (cur[x] + cur[y]) / 2
        up = np.cross(v[a] - v[p], v[b] - v[p]) + np.cross(v[a] - v[b], v[q] - v[b])
        for tt in (t1, t2):
            gain[
                (np.cross(v[tt[:, 1]] - v[tt[:, 0]], v[tt[:, 2]] - v[tt[:, 0]]) * up).sum(1) <= 0
            ] = 0
        present = set(polygon_edge_keys(list(t), n).tolist()) | set(other.tolist())
        busy = np.zeros(len(t), bool)
        done = []
        for m in np.argsort(-gain, kind="stable").tolist():
            if gain[m] <= 0:
                break
            key = int(min(p[m], q[m]) * n + max(p[m], q[m]))
            if busy[x[m]] or busy[y[m]] or key in present:
                continue
            done.append((x[m], y[m], t[x[m]].copy(), t[y[m]].copy()))
            t[x[m]], t[y[m]] = t1[m], t2[m]
            busy[x[m]] = busy[y[m]] = True
            present.add(key)
        if not done:
            break
        while done:  # undo the flips whose faces cut anything, until none does
            hit = self_intersecting_mask(PolyMesh.from_polygons(v, [*t, *rest]))[: len(t)]
            back = [d for d in done if hit[d[0]] or hit[d[1]]]
            if not back:
                break
            for xi, yi, s0, r0 in back:
                t[xi], t[yi] = s0, r0
            done = [d for d in done if not (hit[d[0]] or hit[d[1]])]
    out, it, ir = [], iter(t), iter(rest)
    for b in is_tri:
        out.append(next(it) if b else next(ir))
    return PolyMesh.from_polygons(v, out)
