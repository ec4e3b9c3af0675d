"""Integer cells as int64 linear keys: sorting keys sorts cells lexicographically (x, y, z),
and a 1-D unique is much faster than a row-wise one."""

from __future__ import annotations

import numpy as np

from lato2.grid import voxelize


def cell_keys(ij: np.ndarray, res: int) -> np.ndarray:
    ij = np.asarray(ij, dtype=np.int64)
    return (ij[:, 0] * res + ij[:, 1]) * res + ij[:, 2]


def cells_from_keys(keys: np.ndarray, res: int) -> np.ndarray:
    keys = np.asarray(keys, dtype=np.int64)
    return np.stack([keys // (res * res), (keys // res) % res, keys % res], axis=1)


def unique_cells(points: np.ndarray, res: int) -> np.ndarray:
    """Cells at ``res`` holding any of ``points``: int32 [C,3], sorted lexicographically."""
    keys = np.unique(cell_keys(voxelize(points, res), res))
    return cells_from_keys(keys, res).astype(np.int32)


def dilate_cells(cells: np.ndarray, res: int, dilation: int) -> np.ndarray:
    """``cells`` grown by ``dilation`` (a (2d+1)^3 box around each, clipped to the grid):
    int32 [C',3], sorted, unique."""
    if dilation < 0:
        raise ValueError(f"dilation must be >= 0, got {dilation}")
    cells = np.asarray(cells, np.int64).reshape(-1, 3)
    if dilation:
        r = np.arange(-dilation, dilation + 1)
        box = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
        cells = np.clip((cells[:, None, :] + box[None]).reshape(-1, 3), 0, res - 1)
    return cells_from_keys(np.unique(cell_keys(cells, res)), res).astype(np.int32)


def point_cells(points: np.ndarray, res: int, dilation: int = 0) -> np.ndarray:
    """The structure of a point cloud: the cells at ``res`` holding a point, dilated by
    ``dilation`` (int32 [C,3], sorted). The V-VAE latent cache and the V-Flow's generation
    both take S from here, so training and generation see the same support."""
    pts = np.asarray(points, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(f"points must be a non-empty [P,3] array, got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError("points contain NaN or inf")
    return dilate_cells(unique_cells(pts, res), res, dilation)
