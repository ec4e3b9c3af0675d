"""Subdivision (x2 upsampling): every voxel becomes its 8 children at twice the resolution.

Children are laid out parent-major (row ``8*i + slot`` is child ``slot`` of parent row i, slot
= ox*4 + oy*2 + oz), so batch contiguity is kept and ``parent`` is ``arange(N) // 8``. The
coarse-to-fine decoder subdivides, scores the children and then ``prune``s them.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lato2.sparse.conv import init_conv_
from lato2.sparse.kernel_map import child_offsets
from lato2.sparse.tensor import SparseTensor


def children_coords(x: SparseTensor) -> Tensor:
    """Coords ``[8N, 4]`` of the children of every voxel of ``x`` at ``2*res``."""
    c = x.coords
    off = child_offsets(c.device).to(c.dtype)
    xyz = (c[:, None, 1:] * 2 + off[None]).reshape(-1, 3)
    return torch.cat([c[:, :1].repeat_interleave(8, dim=0), xyz], dim=1)


def _children(x: SparseTensor) -> tuple[Tensor, dict]:
    """Children coords plus the cache every tensor on them shares (cached on the parent)."""
    return x.cached(("children",), lambda: (children_coords(x), {}))


def subdivide(x: SparseTensor, child_feats: Tensor | None = None) -> SparseTensor:
    """The 8 children of every voxel; features ``child_feats`` ``[8N, C]`` or, by default,
    each child repeats its parent's features."""
    n = x.num_voxels
    if child_feats is None:
        child_feats = x.feats.repeat_interleave(8, dim=0)
    elif child_feats.ndim != 2 or child_feats.shape[0] != 8 * n:
        raise ValueError(f"child_feats must be [{8 * n}, C], got {tuple(child_feats.shape)}")
    coords, cache = _children(x)
    return SparseTensor(coords, child_feats, 2 * x.res, x.batch_size, cache=cache, check=False)


def conv_transpose_weight_to_sparse(weight: Tensor) -> Tensor:
    """``nn.ConvTranspose3d(k=2, s=2)`` weight ``[C_in, C_out, 2, 2, 2]`` -> ``[C_in, 8, C_out]``."""
    c_in, c_out = weight.shape[:2]
    return weight.permute(0, 2, 3, 4, 1).reshape(c_in, 8, c_out)


class SparseSubdivide(nn.Module):
    """x2 upsampling into 8 children: a learned per-child linear map (the sparse form of a
    kernel-2 stride-2 transposed conv) when ``out_channels`` is given, else a plain repeat."""

    def __init__(
        self, in_channels: int, out_channels: int | None = None, bias: bool = True
    ) -> None:
        super().__init__()
        self.in_channels, self.out_channels = in_channels, out_channels
        self.weight: nn.Parameter | None = None
        self.bias: nn.Parameter | None = None
        if out_channels is not None:
            self.weight = nn.Parameter(torch.empty(in_channels, 8, out_channels))
            self.bias = nn.Parameter(torch.empty(out_channels)) if bias else None
            # nn.ConvTranspose3d's default init takes fan_in from its C_out * 2^3 dimension.
            init_conv_(self.weight, self.bias, 8 * out_channels)

    def forward(self, x: SparseTensor) -> SparseTensor:
        if self.weight is None:
            return subdivide(x)
        if x.num_channels != self.in_channels:
            raise ValueError(f"expected {self.in_channels} channels, got {x.num_channels}")
        out = x.feats @ self.weight.reshape(self.in_channels, -1)
        out = out.reshape(-1, self.weight.shape[2])
        if self.bias is not None:
            out = out + self.bias.to(out.dtype)
        return subdivide(x, out)
