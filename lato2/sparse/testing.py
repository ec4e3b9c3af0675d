"""Seeded synthetic voxel sets for tests and benchmarks (not used by models)."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from lato2.grid import cell_centers
from lato2.sparse.tensor import SparseTensor


def random_coords(n: int, res: int, generator: torch.Generator) -> Tensor:
    """``min(n, res^3)`` unique random voxels ``[n,3]`` int64, in random row order."""
    flat = torch.randperm(res**3, generator=generator)[: min(n, res**3)]
    return torch.stack([flat // (res * res), (flat // res) % res, flat % res], dim=1)


def random_sparse(
    counts: list[int],
    res: int,
    channels: int,
    seed: int = 0,
    dtype: torch.dtype = torch.float32,
) -> SparseTensor:
    """A batch with ``counts[i]`` random voxels in sample i and N(0,1) features."""
    g = torch.Generator().manual_seed(seed)
    coords = [random_coords(n, res, g) for n in counts]
    feats = [torch.randn(c.shape[0], channels, generator=g, dtype=dtype) for c in coords]
    return SparseTensor.from_list(coords, feats, res)


def shell_coords(res: int, thickness: float) -> Tensor:
    """Voxels ``[n,3]`` whose centres lie within ``thickness`` voxels of a sphere of radius
    0.4 (in [-0.5,0.5]^3 units): a surface-like voxel set, as the V-VAE sees."""
    c = torch.from_numpy(cell_centers(np.arange(res), res))
    x, y, z = torch.meshgrid(c, c, c, indexing="ij")
    r = torch.sqrt(x * x + y * y + z * z)
    ijk = torch.nonzero((r - 0.4).abs() * res <= thickness / 2)
    return ijk.to(torch.int64)
