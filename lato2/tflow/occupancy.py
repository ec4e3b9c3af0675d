"""The coarse occupancy S that the T-Flow's geometric context reads, as a dense grid.

`TFlow` takes S as a dense ``[B,1,R,R,R]`` float tensor (1 = occupied): at R = 16..64 it is at
most 262K cells per mesh, and a dense conv3d is then simpler and faster than a sparse one.
`occupancy_grid` builds it from per-mesh cell lists (the V-VAE's active latent cells, or a
generated structure); `voxelize_vertices` gives S from a vertex set when nothing else is
given (editing an existing mesh), with `lato2.grid`'s convention.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from lato2.grid import voxelize_tensor


def voxelize_vertices(vertices: Tensor, res: int) -> Tensor:
    """The unique cells ``[C,3]`` (int64, sorted) holding a vertex: index
    ``floor((p + 0.5) * res)``, clamped into ``[0, res)``."""
    if vertices.dim() != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must be [N,3], got shape {tuple(vertices.shape)}")
    if not torch.isfinite(vertices).all():
        raise ValueError("vertices contain NaN or inf")
    return torch.unique(voxelize_tensor(vertices, res), dim=0)


def occupancy_grid(coords_list: Sequence[Tensor], res: int) -> Tensor:
    """Dense occupancy ``[B,1,res,res,res]`` float32, 1 at each mesh's listed int cells ``[C_b,3]``
    (duplicates are harmless; an empty list gives an empty grid)."""
    if not coords_list:
        raise ValueError("occupancy_grid needs at least one mesh")
    device = coords_list[0].device
    grid = torch.zeros(len(coords_list), res**3, device=device)
    for b, ij in enumerate(coords_list):
        if ij.dim() != 2 or ij.shape[1] != 3 or ij.dtype.is_floating_point:
            raise ValueError(f"mesh {b}: cells must be int [C,3], got {ij.dtype} {tuple(ij.shape)}")
        if ij.numel() and (ij.min() < 0 or ij.max() >= res):
            raise ValueError(f"mesh {b}: cells outside [0, {res})")
        ij = ij.long().to(device)
        grid[b].index_fill_(0, (ij[:, 0] * res + ij[:, 1]) * res + ij[:, 2], 1.0)
    return grid.view(-1, 1, res, res, res)
