"""Polygon mesh container shared by every stage.

Faces are stored flat (``face_index`` + ``face_size``) so that quads and n-gons survive every
step: the artist's polygon edges are the ground truth the T-VAE learns, and a triangulated
mesh would add diagonals that were never authored.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np


def flat_half_edges(face_index: np.ndarray, face_size: np.ndarray) -> np.ndarray:
    """[sum(face_size),2] the directed edges (a->b) of polygons stored flat (``face_index``
    concatenated, ``face_size`` sides each), in winding order; the one implementation that
    `PolyMesh.half_edges` and `lato2.topology.close.half_edges` share."""
    a = np.asarray(face_index, np.int64)
    if not a.size:
        return np.zeros((0, 2), np.int64)
    ends = np.cumsum(face_size)
    nxt = np.arange(a.size) + 1
    nxt[ends - 1] = ends - np.asarray(face_size)
    return np.stack([a, a[nxt]], axis=1)


@dataclass(frozen=True)
class PolyMesh:
    vertices: np.ndarray  # [V,3] float64
    face_index: np.ndarray  # [sum(face_size)] int64, polygons concatenated
    face_size: np.ndarray  # [F] int64, sides of each polygon (>= 3)

    def __post_init__(self) -> None:
        v = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        fi = np.ascontiguousarray(self.face_index, dtype=np.int64).reshape(-1)
        fs = np.ascontiguousarray(self.face_size, dtype=np.int64).reshape(-1)
        if int(fs.sum()) != fi.size:
            raise ValueError(f"face_size sums to {int(fs.sum())} but face_index has {fi.size}")
        if fs.size and fs.min() < 3:
            raise ValueError("every polygon needs at least 3 corners")
        if fi.size and (fi.min() < 0 or fi.max() >= len(v)):
            raise ValueError("face index out of range")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "face_index", fi)
        object.__setattr__(self, "face_size", fs)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_polygons(cls, vertices: np.ndarray, polygons: Iterable[Sequence[int]]) -> PolyMesh:
        polys = [np.asarray(p, dtype=np.int64).reshape(-1) for p in polygons]
        if polys:
            fi = np.concatenate(polys)
            fs = np.array([len(p) for p in polys], dtype=np.int64)
        else:
            fi = np.zeros(0, np.int64)
            fs = np.zeros(0, np.int64)
        return cls(np.asarray(vertices, dtype=np.float64), fi, fs)

    @classmethod
    def from_triangles(cls, vertices: np.ndarray, faces: np.ndarray) -> PolyMesh:
        faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        return cls(vertices, faces.reshape(-1), np.full(len(faces), 3, np.int64))

    # ------------------------------------------------------------------ views
    @property
    def num_vertices(self) -> int:
        return len(self.vertices)

    @property
    def num_faces(self) -> int:
        return len(self.face_size)

    @property
    def face_offsets(self) -> np.ndarray:
        """[F+1] start of each polygon in ``face_index``."""
        return np.concatenate([[0], np.cumsum(self.face_size)]).astype(np.int64)

    def polygons(self) -> list[np.ndarray]:
        return np.split(self.face_index, self.face_offsets[1:-1]) if self.num_faces else []

    def counts(self) -> dict[str, int]:
        fs = self.face_size
        return {
            "num_tri": int((fs == 3).sum()),
            "num_quad": int((fs == 4).sum()),
            "num_ngon": int((fs > 4).sum()),
        }

    def half_edges(self) -> np.ndarray:
        """[sum(face_size),2] directed boundary edges (a->b) of every polygon, in winding order."""
        return flat_half_edges(self.face_index, self.face_size)

    def edges(self) -> np.ndarray:
        """Unique undirected polygon edges, int64 [E,2], i<j, sorted lexicographically."""
        he = self.half_edges()
        if not len(he):
            return np.zeros((0, 2), np.int64)
        e = np.sort(he, axis=1)
        e = e[e[:, 0] != e[:, 1]]
        nv = max(self.num_vertices, 1)
        keys = np.unique(e[:, 0] * nv + e[:, 1])  # 1-D unique on int64 keys: fast, same order
        return np.stack([keys // nv, keys % nv], axis=1)

    def face_normals(self) -> np.ndarray:
        """[F,3] unit Newell normal of each polygon, by its winding (zero where degenerate):
        the plane a non-planar quad or n-gon leans in, not that of one of its triangles."""
        he = self.half_edges()
        if not len(he):
            return np.zeros((0, 3))
        v = np.asarray(self.vertices, np.float64)
        cr = np.cross(v[he[:, 0]], v[he[:, 1]])
        s = np.add.reduceat(cr, self.face_offsets[:-1], axis=0)
        norm = np.linalg.norm(s, axis=1, keepdims=True)
        return s / np.where(norm > 0, norm, 1.0)

    def face_centroids(self) -> np.ndarray:
        """[F,3] mean of each polygon's corners."""
        if not self.num_faces:
            return np.zeros((0, 3))
        v = np.asarray(self.vertices, np.float64)[self.face_index]
        return np.add.reduceat(v, self.face_offsets[:-1], axis=0) / self.face_size[:, None]

    def triangulate(self) -> tuple[np.ndarray, np.ndarray]:
        """Fan triangulation: (triangles [T,3] int64, polygon id per triangle [T] int64)."""
        fs = self.face_size
        if not fs.size:
            return np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
        ntri = fs - 2
        poly_id = np.repeat(np.arange(len(fs)), ntri)
        start = np.repeat(self.face_offsets[:-1], ntri)
        k = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri)
        fi = self.face_index
        tris = np.stack([fi[start], fi[start + k + 1], fi[start + k + 2]], axis=1)
        return tris, poly_id

    def num_components(self) -> int:
        """Connected components of the face graph (vertices joined by polygon edges).

        Unreferenced vertices do not count: they are not part of any surface.
        """
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        e = self.edges()
        if not len(e):
            return 0
        used, inv = np.unique(e, return_inverse=True)
        a, b = inv.reshape(-1, 2).T
        graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(used.size, used.size))
        return int(connected_components(graph, directed=False)[0])

    def is_watertight(self) -> bool:
        """Closed 2-manifold edges: every polygon edge is shared by exactly two polygons."""
        he = self.half_edges()
        if not len(he):
            return False
        _, counts = np.unique(np.sort(he, axis=1), axis=0, return_counts=True)
        return bool((counts == 2).all())

    def with_vertices(self, vertices: np.ndarray) -> PolyMesh:
        return PolyMesh(vertices, self.face_index, self.face_size)

    def welded(self) -> PolyMesh:
        """Vertices at exactly the same position merged into one, in lexicographic order.

        Triangle formats (GLB/glTF/STL) split a vertex at every attribute seam; without this
        the faces on either side of a seam share no vertex, so no edge crosses it.
        """
        verts, inv = np.unique(self.vertices, axis=0, return_inverse=True)
        return PolyMesh(verts, inv.reshape(-1)[self.face_index], self.face_size)

    def welded_in_order(self) -> tuple[PolyMesh, np.ndarray]:
        """Vertices at exactly the same position merged into the first of them, the rest
        kept in their order, and ``[V]`` each old vertex's new index. A mesh with no such
        vertices comes back as it is (and the identity).

        Why beside `welded`: an edit's output should keep the input's vertex order, and a
        triangle format (GLB, STL) splits a vertex at every seam, which leaves each face
        with free edges, so an edit would see every edge as a rim."""
        _, first, inv = np.unique(self.vertices, axis=0, return_index=True, return_inverse=True)
        inv = inv.reshape(-1)
        if len(first) == self.num_vertices:
            return self, np.arange(self.num_vertices)
        order = np.argsort(first)  # unique positions in first-occurrence order
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        new_id = rank[inv]
        return PolyMesh(
            self.vertices[first[order]], new_id[self.face_index], self.face_size
        ), new_id

    def without_repeated_faces(self) -> tuple[PolyMesh, int]:
        """The mesh with every polygon that repeats an earlier one's corners (in any order or
        winding) dropped, and how many went.

        Why: double-sided parts repeat each polygon reversed (common in game assets). An edge
        of such a sheet's rim then has two faces, so it never reads as a boundary edge, and
        an edit that must close the rim cannot see it."""
        polys = self.polygons()
        seen: set[tuple[int, ...]] = set()
        keep = np.ones(len(polys), bool)
        for k, p in enumerate(polys):
            key = tuple(sorted(p.tolist()))
            keep[k] = key not in seen
            seen.add(key)
        if keep.all():
            return self, 0
        kept = [p for p, k in zip(polys, keep, strict=True) if k]
        return PolyMesh.from_polygons(self.vertices, kept), int((~keep).sum())

    def without_unused(self) -> PolyMesh:
        """The vertices that no face uses dropped, the rest in their order (a mesh with no
        face comes back as it is: its vertices are all it has)."""
        if not self.num_faces:
            return self
        used = np.zeros(self.num_vertices, bool)
        used[self.face_index] = True
        if used.all():
            return self
        new_id = np.cumsum(used) - 1
        return PolyMesh(self.vertices[used], new_id[self.face_index], self.face_size)
