"""The structure S: the latent cells on which the V-Flow samples and the V-VAE decodes.

The paper's S comes from a learned structure flow (images); from a point cloud the occupied
cells are S. Training and generation must use the *same* S: the store's ``coarse_coords``
also hold cells reached only by a ground-truth vertex, which no condition cloud reveals, so
the latent cache encodes on the cells of the stored surface points (`latents.vvae_support:
points`, `lato2.data.cells.point_cells`) and generation voxelises the condition the same way.
Anything else that maps a condition to cells (a later learned structure flow) plugs in as a
`StructureFn`.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from lato2.data.cells import point_cells


class StructureFn(Protocol):
    """``(points [P,3] in [-0.5, 0.5], res) -> cells int32 [C,3]``, sorted row-major, unique."""

    def __call__(self, points: np.ndarray, res: int) -> np.ndarray: ...


class PointStructure:
    """S = the condition cloud's occupied cells, dilated by ``dilation`` (a `StructureFn`)."""

    def __init__(self, dilation: int = 0) -> None:
        self.dilation = dilation

    def __call__(self, points: np.ndarray, res: int) -> np.ndarray:
        return point_cells(points, res, self.dilation)
