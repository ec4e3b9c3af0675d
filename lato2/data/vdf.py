"""Vertex Displacement Field sampling: surface points with normals and vectors to vertices.

Four equal parts, as the authors' release does ("dora"-style): area-weighted face points,
face points on uniformly chosen faces, edge points weighted by edge length, and edge points
on uniformly chosen edges. Face modes sample the fan triangles of the polygons; edge modes
sample the polygon edges (the artist's edges, never fan diagonals).

Each point carries displacements ``v_j - p`` to three vertices in a canonical order that does
not depend on winding or vertex numbering: sorted by vertex position (x, then y, then z; ties
by index). For an edge point the three are (lower endpoint, upper endpoint, midpoint of the
two opposite vertices); a boundary edge uses its single opposite vertex.

Per-triangle and per-edge quantities are tabulated once (float64 then float32); points only
gather one table row each, so the per-point work is a few float32 array operations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lato2.data.adjacency import edge_adjacency
from lato2.mesh.errors import DegenerateMeshError
from lato2.mesh.polymesh import PolyMesh

__all__ = [
    "CONDITION_MODE",
    "MODES",
    "PSEUDO_THIRD_MODES",
    "DegenerateMeshError",
    "VdfSample",
    "canonical_rank",
    "sample_vdf",
]

MODES: tuple[str, ...] = ("face_area", "face_uniform", "edge_length", "edge_uniform")
# modes whose third displacement points at a pseudo-vertex (an edge point's opposite midpoint),
# not at a mesh vertex; the other slots of every mode are mesh vertices
PSEUDO_THIRD_MODES: tuple[int, ...] = (MODES.index("edge_length"), MODES.index("edge_uniform"))
# the mode a condition cloud is drawn like: area-weighted surface points, which a scan also
# gives; the others are dense where the tessellation is fine or lie on the true edges
CONDITION_MODE = MODES.index("face_area")
DEGENERATE_CROSS = 1e-12  # |cross| at or below this: a zero-area triangle (unit-cube space)
NORMALIZE_EPS = 1e-8  # as the release: d / (|d| + eps)


@dataclass(frozen=True)
class VdfSample:
    points: np.ndarray  # [K,3] float32
    normals: np.ndarray  # [K,3] float32, unit length
    vdf: np.ndarray  # [K,9] float32, three displacements in canonical order
    mode: np.ndarray  # [K] uint8 index into MODES; points are grouped by mode in MODES order


def canonical_rank(vertices: np.ndarray) -> np.ndarray:
    """[V] rank of each vertex sorted by (x, y, z, index): the canonical vertex order."""
    v = np.asarray(vertices)
    order = np.lexsort((np.arange(len(v)), v[:, 2], v[:, 1], v[:, 0]))
    rank = np.empty(len(v), dtype=np.int64)
    rank[order] = np.arange(len(v))
    return rank


def _unit(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norm = np.linalg.norm(x, axis=-1)
    safe = np.where(norm > 0, norm, 1.0)
    return x / safe[..., None], norm


def _face_table(v: np.ndarray, tris: np.ndarray, rank: np.ndarray):
    """Per triangle, channel-major float32 [18,T]: canonical corners a, b, c (0:9), unit normal
    (9:12), b - a (12:15), c - a (15:18); and float64 area [T] (0 for a degenerate one)."""
    v64 = v.astype(np.float64)
    a, b, c = (v64[tris[:, k]] for k in range(3))
    normal, cross = _unit(np.cross(b - a, c - a))  # winding order: the normal keeps its side
    area = np.where(cross > DEGENERATE_CROSS, 0.5 * cross, 0.0)
    canon = v[np.take_along_axis(tris, np.argsort(rank[tris], axis=1), axis=1)]  # [T,3,3]
    parts = [canon.reshape(-1, 9), normal, canon[:, 1] - canon[:, 0], canon[:, 2] - canon[:, 0]]
    return np.ascontiguousarray(np.concatenate(parts, axis=1).T, dtype=np.float32), area


def _edge_table(mesh: PolyMesh, v: np.ndarray, face: np.ndarray, area: np.ndarray, rank):
    """Per polygon edge, channel-major float32 [15,E]: low end, high end, opposite
    pseudo-vertex (0:9), normal (9:12), high - low (12:15); and float64 length [E], 0 for an
    edge with no non-degenerate adjacent triangle (never sampled)."""
    adj = edge_adjacency(mesh, area > 0)
    e = adj.edges
    ends = np.where((rank[e[:, 0]] > rank[e[:, 1]])[:, None], e[:, ::-1], e)
    has = adj.tri >= 0  # [E,2]
    tri = np.where(has, adj.tri, 0)
    face_normal = face[9:12].T.astype(np.float64)
    normal, norm = _unit((face_normal[tri] * has[..., None]).sum(axis=1))
    # Opposing normals (a folded sheet) cancel; fall back to the first face's normal.
    normal = np.where((norm > 1e-6)[:, None], normal, face_normal[tri[:, 0]])
    opp = np.where(has, adj.opposite, adj.opposite[:, :1])
    third = 0.5 * (v[opp[:, 0]].astype(np.float64) + v[opp[:, 1]])
    lo, hi = v[ends[:, 0]], v[ends[:, 1]]
    length = np.where(has[:, 0], np.linalg.norm(hi.astype(np.float64) - lo, axis=1), 0.0)
    table = np.concatenate([lo, hi, third, normal, hi - lo], axis=1).T
    return np.ascontiguousarray(table, dtype=np.float32), length


def _choose(rng: np.random.Generator, weight: np.ndarray, n: int, uniform: bool) -> np.ndarray:
    """Indices of ``n`` rows: proportional to ``weight`` or uniform over rows with weight > 0.

    Weighted draws search sorted uniforms (several times faster than unsorted queries) and
    are then shuffled, which gives the same distribution as independent draws.
    """
    if uniform:
        usable = np.flatnonzero(weight > 0)
        return usable[rng.integers(0, len(usable), size=n)]
    cdf = np.cumsum(weight)
    idx = np.searchsorted(cdf, np.sort(rng.random(n)) * cdf[-1], side="right")
    rng.shuffle(idx)
    return np.minimum(idx, len(weight) - 1)


def _points(rng: np.random.Generator, table: np.ndarray, idx: np.ndarray, face: bool):
    """Channel-major [3,n] points on the chosen rows and their gathered table columns."""
    cols = np.take(table, idx, axis=1)
    if face:
        uv = rng.random((2, len(idx)), dtype=np.float32)
        uv = np.where(uv.sum(axis=0) > 1, 1 - uv, uv)  # fold onto the triangle
        return cols[0:3] + uv[0] * cols[12:15] + uv[1] * cols[15:18], cols
    t = rng.random(len(idx), dtype=np.float32)
    return cols[0:3] + t * cols[12:15], cols


def _write(out: tuple[np.ndarray, ...], p: np.ndarray, cols: np.ndarray, normalize: bool) -> None:
    """Fill row-major outputs from channel-major work arrays (long inner loops, no [.,3] ops)."""
    points, normals, vdf = out
    d = cols[0:9].reshape(3, 3, -1) - p  # [vertex, xyz, n]
    if normalize:
        d /= np.sqrt((d * d).sum(axis=1))[:, None] + np.float32(NORMALIZE_EPS)
    points.T[:] = p
    normals.T[:] = cols[9:12]
    vdf.T.reshape(3, 3, -1)[:] = d


def sample_vdf(
    mesh: PolyMesh, num_points: int, rng: np.random.Generator, normalize: bool
) -> VdfSample:
    """``num_points`` (a multiple of 4) VDF samples of ``mesh``, grouped by mode.

    Zero-area triangles get no face points and do not count as an edge's neighbour; a mesh
    whose total area is 0 raises DegenerateMeshError. ``normalize`` makes each displacement a
    unit vector; otherwise ``points + vdf[:, 3j:3j+3]`` is the vertex itself (float32).
    """
    if num_points <= 0 or num_points % 4:
        raise ValueError(f"num_points must be a positive multiple of 4, got {num_points}")
    v = np.asarray(mesh.vertices, dtype=np.float32)
    tris, _ = mesh.triangulate()
    rank = canonical_rank(v)
    face, area = _face_table(v, tris, rank)
    if not area.size or area.sum() <= 0:
        raise DegenerateMeshError("mesh has zero surface area")
    edge, length = _edge_table(mesh, v, face, area, rank)

    n = num_points // 4
    points = np.empty((num_points, 3), np.float32)
    normals = np.empty((num_points, 3), np.float32)
    vdf = np.empty((num_points, 9), np.float32)
    for m in range(4):
        table, weight = (face, area) if m < 2 else (edge, length)
        p, cols = _points(rng, table, _choose(rng, weight, n, uniform=m % 2 == 1), face=m < 2)
        sl = slice(m * n, (m + 1) * n)
        _write((points[sl], normals[sl], vdf[sl]), p, cols, normalize)
    mode = np.repeat(np.arange(4, dtype=np.uint8), n)
    return VdfSample(points=points, normals=normals, vdf=vdf, mode=mode)
