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
