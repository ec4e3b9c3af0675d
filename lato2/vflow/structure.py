"""The structure S: the latent cells on which the V-Flow samples and the V-VAE decodes.

The paper's S comes from a learned structure flow (images); from a point cloud the occupied
cells are S. Training and generation must use the *same* S: the store's ``coarse_coords``
also hold cells reached only by a ground-truth vertex, which no condition cloud reveals, so
the flow trains on the cells of the stored surface points (`point_structure`) instead.
Anything that maps a condition to cells (a later learned structure flow) plugs in as a
`StructureFn`.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from lato2.data.cells import cell_keys, cells_from_keys, unique_cells


class StructureFn(Protocol):
    """``(points [P,3] in [-0.5, 0.5], res) -> cells int32 [C,3]``, sorted row-major, unique."""

    def __call__(self, points: np.ndarray, res: int) -> np.ndarray: ...


def point_structure(points: np.ndarray, res: int, dilation: int = 0) -> np.ndarray:
    """Cells at ``res`` holding a point, grown by ``dilation`` cells (a 3x3x3 box per step,
    clipped to the grid): dilation covers vertices that sit just outside the sampled
    surface's cells, at the cost of more tokens."""
    if dilation < 0:
        raise ValueError(f"dilation must be >= 0, got {dilation}")
    pts = np.asarray(points, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(f"points must be a non-empty [P,3] array, got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError("points contain NaN or inf")
    cells = unique_cells(pts, res).astype(np.int64)
    if dilation:
        r = np.arange(-dilation, dilation + 1)
        box = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
        grown = np.clip((cells[:, None, :] + box[None]).reshape(-1, 3), 0, res - 1)
        cells = cells_from_keys(np.unique(cell_keys(grown, res)), res)
    return cells.astype(np.int32)


class PointStructure:
    """`point_structure` with a fixed dilation, as a `StructureFn`."""

    def __init__(self, dilation: int = 0) -> None:
        self.dilation = dilation

    def __call__(self, points: np.ndarray, res: int) -> np.ndarray:
        return point_structure(points, res, self.dilation)
