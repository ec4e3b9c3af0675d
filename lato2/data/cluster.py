"""Vertex clustering on the finest grid, as the authors' release does before sampling.

The V-VAE can only represent one vertex per fine voxel, so vertices sharing a voxel are merged
into one at their mean *before* the VDF is sampled: the training targets then describe exactly
the mesh the decoder is able to reproduce. Faces that collapse are removed afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lato2.data.cells import cell_keys, cells_from_keys
from lato2.grid import to_offset, voxelize
from lato2.mesh.polymesh import PolyMesh


@dataclass(frozen=True)
class ClusteredMesh:
    mesh: PolyMesh  # clustered mesh; vertices sorted by fine voxel (x, then y, then z)
    fine_coords: np.ndarray  # [V,3] int32 fine voxel of each vertex (unique rows)
    fine_offsets: np.ndarray  # [V,3] float32 sub-voxel offset, half-voxel units
    num_collisions: int  # input vertices merged into another one (V_in - occupied voxels)
    num_dropped_faces: int  # polygons removed as degenerate or duplicate


def _drop_repeated_corners(mesh_index: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Mask of corners to keep: a corner equal to the next one (cyclically) is dropped.

    Dropping every corner that equals its successor collapses each run of equal corners to one.
    """
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    nxt = np.arange(mesh_index.size) + 1
    nxt[starts + sizes - 1] = starts
    return mesh_index != mesh_index[nxt]


def _distinct_corners(face_index: np.ndarray, sizes: np.ndarray, nv: int) -> np.ndarray:
    """[P,2] unique (polygon, vertex) pairs, sorted by polygon then vertex."""
    poly = np.repeat(np.arange(len(sizes), dtype=np.int64), sizes)
    pairs = np.unique(poly * nv + face_index)
    return np.stack([pairs // nv, pairs % nv], axis=1)


def _first_of_each_vertex_set(pairs: np.ndarray, num_faces: int) -> np.ndarray:
    """Bool [F]: polygon is the first one (in input order) with its vertex set."""
    keep = np.zeros(num_faces, dtype=bool)
    count = np.bincount(pairs[:, 0], minlength=num_faces)
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    for n in np.unique(count[count > 0]):  # group by set size: rows of equal length compare
        polys = np.flatnonzero(count == n)
        rows = pairs[start[polys][:, None] + np.arange(n), 1]
        _, first = np.unique(rows, axis=0, return_index=True)
        keep[polys[first]] = True
    return keep


def _simple_loops(corners: list[int]) -> list[list[int]]:
    """Split a polygon that revisits a vertex (``a b c d b e``) into its simple loops
    (``b c d`` and ``a b e``); loops of fewer than 3 corners are dropped."""
    loops: list[list[int]] = []
    path: list[int] = []
    for v in corners:
        if v in path:
            k = path.index(v)
            loops.append(path[k:])
            path = path[: k + 1]
        else:
            path.append(v)
    loops.append(path)
    return [loop for loop in loops if len(loop) >= 3]


def _split_non_simple(
    face_index: np.ndarray, sizes: np.ndarray, nv: int
) -> tuple[np.ndarray, np.ndarray, int]:
    """Replace every polygon that repeats a corner by its simple loops, in place of it.

    Clustering can fold a polygon onto itself (``a b c b``); such a polygon has no
    well-defined interior, and its edge cycle is not a face the T-VAE could recover.
    Returns the new (face_index, sizes) and how many polygons were split or dropped.
    """
    distinct = np.bincount(_distinct_corners(face_index, sizes, nv)[:, 0], minlength=len(sizes))
    bad = np.flatnonzero(distinct < sizes)
    if not bad.size:
        return face_index, sizes, 0
    polys = np.split(face_index, np.cumsum(sizes)[:-1])
    out: list[np.ndarray] = []
    for i, p in enumerate(polys):
        if distinct[i] < sizes[i]:
            out.extend(np.asarray(loop, np.int64) for loop in _simple_loops(p.tolist()))
        else:
            out.append(p)
    new_sizes = np.array([len(p) for p in out], dtype=sizes.dtype)
    new_index = np.concatenate(out) if out else face_index[:0]
    return new_index, new_sizes, int(bad.size)


def cluster_vertices(mesh: PolyMesh, res: int) -> ClusteredMesh:
    """Merge the vertices of each fine voxel at their mean and clean the polygons up.

    Order of cleanup (as the release): remap corners, drop repeated consecutive corners,
    split polygons that still revisit a vertex into their simple loops, drop polygons with
    < 3 distinct corners, drop duplicate polygons (same vertex set, the
    first one is kept), drop unreferenced vertices. Surviving polygons keep their order.
    """
    if mesh.num_vertices == 0:
        raise ValueError("mesh has no vertices")
    ij = voxelize(mesh.vertices, res)
    keys, inverse = np.unique(cell_keys(ij, res), return_inverse=True)
    inverse = inverse.reshape(-1)
    count = np.bincount(inverse, minlength=len(keys)).astype(np.float64)
    mean = (
        np.stack(
            [
                np.bincount(inverse, weights=mesh.vertices[:, a], minlength=len(keys))
                for a in range(3)
            ],
            axis=1,
        )
        / count[:, None]
    )
    cell = cells_from_keys(keys, res)

    fi = inverse[mesh.face_index]
    sizes = mesh.face_size
    if fi.size:
        keep_corner = _drop_repeated_corners(fi, sizes)
        poly = np.repeat(np.arange(len(sizes)), sizes)
        fi = fi[keep_corner]
        sizes = np.bincount(poly[keep_corner], minlength=len(sizes))
        fi, sizes, num_split = _split_non_simple(fi, sizes, len(keys))
        pairs = _distinct_corners(fi, sizes, len(keys))
        distinct = np.bincount(pairs[:, 0], minlength=len(sizes))
        keep_face = (distinct >= 3) & _first_of_each_vertex_set(pairs, len(sizes))
        fi = fi[np.repeat(keep_face, sizes)]
        num_dropped = int(len(sizes) - keep_face.sum()) + num_split
        sizes = sizes[keep_face]
    else:
        num_dropped = 0

    used = np.zeros(len(keys), dtype=bool)
    used[fi] = True
    remap = np.cumsum(used) - 1
    clustered = PolyMesh(mean[used], remap[fi], sizes)
    return ClusteredMesh(
        mesh=clustered,
        fine_coords=cell[used].astype(np.int32),
        fine_offsets=to_offset(mean[used], cell[used], res).astype(np.float32),
        num_collisions=int(mesh.num_vertices - len(keys)),
        num_dropped_faces=num_dropped,
    )
