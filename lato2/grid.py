"""The one grid convention shared by every module.

Space is the cube [-0.5, 0.5]^3. At resolution ``res`` the cell of index i (per axis) spans
[i/res - 0.5, (i+1)/res - 0.5) and its centre is (i + 0.5)/res - 0.5. Sub-voxel offsets are
stored in half-voxel units: offset = (p - centre) * 2 * res, in [-1, 1].
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from torch import Tensor


def voxelize(points: np.ndarray, res: int) -> np.ndarray:
    """Integer cell index [N,3] (int64) of each point, clamped into [0, res-1]."""
    ij = np.floor((np.asarray(points, dtype=np.float64) + 0.5) * res).astype(np.int64)
    return np.clip(ij, 0, res - 1)


def cell_centers(ij: np.ndarray, res: int) -> np.ndarray:
    return (np.asarray(ij, dtype=np.float64) + 0.5) / res - 0.5


def to_offset(points: np.ndarray, ij: np.ndarray, res: int) -> np.ndarray:
    """Sub-voxel offset in half-voxel units, clipped to [-1, 1]."""
    return np.clip((np.asarray(points, np.float64) - cell_centers(ij, res)) * 2.0 * res, -1.0, 1.0)


def from_offset(ij: np.ndarray, offset: np.ndarray, res: int) -> np.ndarray:
    return cell_centers(ij, res) + np.asarray(offset, np.float64) / (2.0 * res)


# The same convention on torch tensors (any device), without importing torch here. Computed
# in float64 so a float32 point gets the same cell as ``voxelize`` gives it.
def voxelize_tensor(points: Tensor, res: int) -> Tensor:
    """``voxelize`` for a torch tensor: int64 cells [N,3], clamped into [0, res-1]."""
    return ((points.double() + 0.5) * res).floor().long().clamp(0, res - 1)


def to_offset_tensor(points: Tensor, ij: Tensor, res: int) -> Tensor:
    """``to_offset`` for torch tensors, in the dtype of ``points``."""
    centre = (ij.double() + 0.5) / res - 0.5
    return ((points.double() - centre) * 2.0 * res).clamp(-1.0, 1.0).to(points.dtype)
